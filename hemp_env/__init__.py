"""hemp_env: the seed paper's 6-DOF Lagrange model of a trailed hemp harvesting aggregate in JAX.

Layers, each importing only those below it: `wrappers` (Gymnasium and SB3 front ends) and
`analysis` (stability and design) <- `envs` (the functional RL environment) <- `physics` (the
Lagrange model). Importing `hemp_env` registers `HempHarvesterStraight-v1` (the straight row),
`HempHarvesterCurved-v1` (curved rows: `hemp_env.envs.row_core`) and `HempHarvesterField-v1`
(a whole field: `hemp_env.envs.field_core`) with Gymnasium.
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
    "LEGACY_ENV_IDS",
    "canonical_env_id",
    "ROW_ENV_ID",
    "FIELD_ENV_ID",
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

ENV_ID = "HempHarvesterStraight-v1"
"""The straight-row task. Version 1: the step integrates the steering actuator and the traction
work with the physics (convergent at the integrator's order) and has the relaxed tyres; the same
task before those revisions was `HempHarvester-v0`."""
ROW_ENV_ID = "HempHarvesterCurved-v1"
"""The curved-row task (built-in, random or recorded rows), on the same step as `ENV_ID`; before
that revision it was registered as `HempHarvester-v1`."""
FIELD_ENV_ID = "HempHarvesterField-v1"
"""The field task: passes and headland turns of a planned field, on the same step."""
LEGACY_ENV_IDS = {"HempHarvester-v0": ENV_ID, "HempHarvester-v1": ROW_ENV_ID}
"""Former ids -> the task they name now. Not registered with Gymnasium (two tasks under one name
made every `gym.make` of the older one warn); run folders and command lines that name them
are read as the current ids (`canonical_env_id`)."""


def canonical_env_id(env_id: str) -> str:
    """The current id of `env_id` (a former id is mapped by `LEGACY_ENV_IDS`)."""
    return LEGACY_ENV_IDS.get(env_id, env_id)


for _id, _entry, _vector in (
        (ENV_ID, "gym_env:HempHarvesterEnv", "vector:HempHarvesterVectorEnv"),
        (ROW_ENV_ID, "row_env:HempHarvesterRowEnv", "row_env:HempHarvesterRowVectorEnv"),
        (FIELD_ENV_ID, "field_env:HempHarvesterFieldEnv",
         "field_env:HempHarvesterFieldVectorEnv")):
    if _id not in _gymnasium.registry:
        _gymnasium.register(id=_id, entry_point=f"hemp_env.wrappers.{_entry}",
                            vector_entry_point=f"hemp_env.wrappers.{_vector}")
# No registered TimeLimit: the env truncates at its own `max_steps` (`episode_duration`, default
# 60 s = 600 steps), which `gymnasium.make(..., max_episode_steps=N)` sets (gym_env.HempHarvesterEnv
# .spec); `env.spec.max_episode_steps` reports it.
