"""hemp_env: the seed paper's 6-DOF Lagrange model of a trailed hemp harvesting aggregate in JAX.

Layers, each importing only those below it: `wrappers` (Gymnasium and SB3 front ends) and
`analysis` (stability and design) <- `envs` (the functional RL environment) <- `physics` (the
Lagrange model). Importing `hemp_env` registers `HempHarvester-v0` (the straight row) and
`HempHarvester-v1` (curved rows: `hemp_env.envs.row_core`) with Gymnasium.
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
    "ROW_ENV_ID",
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
ROW_ENV_ID = "HempHarvester-v1"
for _id, _entry, _vector in (
        (ENV_ID, "gym_env:HempHarvesterEnv", "vector:HempHarvesterVectorEnv"),
        (ROW_ENV_ID, "row_env:HempHarvesterRowEnv", "row_env:HempHarvesterRowVectorEnv")):
    if _id not in _gymnasium.registry:
        _gymnasium.register(id=_id, entry_point=f"hemp_env.wrappers.{_entry}",
                            vector_entry_point=f"hemp_env.wrappers.{_vector}")
# No registered TimeLimit: the env truncates at its own `max_steps` (`episode_duration`, default
# 60 s = 600 steps), which `gymnasium.make(..., max_episode_steps=N)` sets (gym_env.HempHarvesterEnv
# .spec); `env.spec.max_episode_steps` reports it.
