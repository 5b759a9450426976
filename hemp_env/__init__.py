"""hemp_env: the seed paper's 6-DOF Lagrange model of a trailed hemp harvesting aggregate in JAX.

Layers, each importing only those below it: `wrappers` (Gymnasium and SB3 front ends) and
`analysis` (stability and design) <- `envs` (the functional RL environment) <- `physics` (the
Lagrange model). Importing `hemp_env` registers `HempHarvesterStraight-v2` (the straight row),
`HempHarvesterCurved-v2` (curved rows: `hemp_env.envs.curved.core`) and `HempHarvesterField-v2`
(a whole field: `hemp_env.envs.field.core`) with Gymnasium, and their former versions `-v1`
(the kernel reward).
"""

import gymnasium as _gymnasium

from hemp_env._jax_setup import prefer_synchronous_cpu_dispatch as _prefer_sync
from hemp_env._jax_setup import protect_from_eigen_wedge as _protect

_protect()  # before any submodule can create a JAX array (see hemp_env._jax_setup)
_prefer_sync()

from hemp_env import envs, physics  # noqa: E402
from hemp_env.envs.common.env_params import EnvParams, make_env_params  # noqa: E402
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
    "FORMER_VERSIONS",
    "CURRENT_ENV_IDS",
    "canonical_env_id",
    "reward_form_of",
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

ENV_ID = "HempHarvesterStraight-v2"
"""The straight-row task. Version history: v2 rewards the task (`TaskRewardParams`: the header
on the crop strip at a priced steering rate, the jackknife and the corridor as constraints);
v1 (still registered) has the six-kernel reward (`RewardParams`) and the step that integrates
the steering actuator and the traction work with the physics; `HempHarvester-v0` was the task
before that step."""
ROW_ENV_ID = "HempHarvesterCurved-v2"
"""The curved-row task (built-in, random or recorded rows), on the same step and reward as
`ENV_ID`; v1 (still registered) has the kernel reward; before that it was `HempHarvester-v1`."""
FIELD_ENV_ID = "HempHarvesterField-v2"
"""The field task: passes and headland turns of a planned field, on the same step and reward;
v1 (still registered) has the kernel reward."""
CURRENT_ENV_IDS = (ENV_ID, ROW_ENV_ID, FIELD_ENV_ID)
"""The current version of each task."""
FORMER_VERSIONS = {"HempHarvesterStraight-v1": ENV_ID, "HempHarvesterCurved-v1": ROW_ENV_ID,
                   "HempHarvesterField-v1": FIELD_ENV_ID}
"""Former versions still registered with Gymnasium (with their kernel reward: `gym.make` warns
that they are out of date) -> the current id of their task."""
LEGACY_ENV_IDS = {"HempHarvester-v0": ENV_ID, "HempHarvester-v1": ROW_ENV_ID}
"""Former ids -> the task they name now. Not registered with Gymnasium (two tasks under one name
made every `gym.make` of the older one warn); run folders and command lines that name them
are read as the current ids (`canonical_env_id`)."""


def canonical_env_id(env_id: str) -> str:
    """The current id of the task `env_id` names (a former version or id is mapped by
    `FORMER_VERSIONS` and `LEGACY_ENV_IDS`): the commands' and run folders' task key."""
    return FORMER_VERSIONS.get(env_id, LEGACY_ENV_IDS.get(env_id, env_id))


def reward_form_of(env_id: str) -> str:
    """The reward form (`make_env_params(reward_form=...)`) of a registered id: "kernels" for a
    former version, "task" for a current one."""
    return "kernels" if env_id in FORMER_VERSIONS or env_id in LEGACY_ENV_IDS else "task"


_ENTRY_POINTS = {
    ENV_ID: ("gym_env:HempHarvesterEnv", "vector:HempHarvesterVectorEnv"),
    ROW_ENV_ID: ("row_env:HempHarvesterRowEnv", "row_env:HempHarvesterRowVectorEnv"),
    FIELD_ENV_ID: ("field_env:HempHarvesterFieldEnv", "field_env:HempHarvesterFieldVectorEnv"),
}
for _id, _task in (*((i, i) for i in CURRENT_ENV_IDS), *FORMER_VERSIONS.items()):
    _entry, _vector = _ENTRY_POINTS[_task]
    if _id not in _gymnasium.registry:
        _gymnasium.register(id=_id, entry_point=f"hemp_env.wrappers.{_entry}",
                            vector_entry_point=f"hemp_env.wrappers.{_vector}",
                            kwargs={"reward_form": reward_form_of(_id)})
# No registered TimeLimit: the env truncates at its own `max_steps` (`episode_duration`, default
# 60 s = 600 steps), which `gymnasium.make(..., max_episode_steps=N)` sets (gym_env.HempHarvesterEnv
# .spec); `env.spec.max_episode_steps` reports it.
