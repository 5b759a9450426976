"""hemp_env: the seed paper's 6-DOF Lagrange model of a trailed hemp harvesting aggregate in JAX.

Layers, each importing only those below it: `wrappers` (Gymnasium and SB3 front ends) and
`analysis` (stability and design) <- `envs` (the functional RL environment) <- `physics` (the
Lagrange model). Importing `hemp_env` registers `HempHarvester-v0` with Gymnasium.
"""

import gymnasium as _gymnasium

from hemp_env._jax_setup import prefer_synchronous_cpu_dispatch as _prefer_sync

_prefer_sync()  # before any submodule can create a JAX array (see hemp_env._jax_setup)

from hemp_env import envs, physics  # noqa: E402
from hemp_env.envs.env_params import EnvParams, make_env_params  # noqa: E402
from hemp_env.physics import dynamics  # noqa: E402
from hemp_env.physics.forces import FieldConditions  # noqa: E402
from hemp_env.physics.params import AggregateParams  # noqa: E402
from hemp_env.physics.simulate import (  # noqa: E402
    SIM_DT,
    Trajectory,
    simulate,
    straight_motion_state,
)

__all__ = [
    "SIM_DT",
    "ENV_ID",
    "AggregateParams",
    "EnvParams",
    "FieldConditions",
    "Trajectory",
    "dynamics",
    "envs",
    "make_env_params",
    "physics",
    "simulate",
    "straight_motion_state",
]
__version__ = "0.1.0"

ENV_ID = "HempHarvester-v0"
if ENV_ID not in _gymnasium.registry:
    _gymnasium.register(
        id=ENV_ID,
        entry_point="hemp_env.wrappers.gym_env:HempHarvesterEnv",
        vector_entry_point="hemp_env.wrappers.vector:HempHarvesterVectorEnv",
        max_episode_steps=600,
    )
