"""hemp_env: the seed paper's 6-DOF Lagrange model of a trailed hemp harvesting aggregate in JAX."""

from hemp_env import dynamics
from hemp_env.forces import FieldConditions
from hemp_env.params import AggregateParams
from hemp_env.simulate import SIM_DT, Trajectory, simulate, straight_motion_state

__all__ = [
    "SIM_DT",
    "AggregateParams",
    "FieldConditions",
    "Trajectory",
    "dynamics",
    "simulate",
    "straight_motion_state",
]
__version__ = "0.1.0"
