"""The functional RL environment of HempHarvesterStraight-v2 (gymnax style, pure JAX).

    from hemp_env import envs
    params = envs.make_env_params("field")
    obs, state = envs.reset(key, params)
    obs, state, reward, terminated, truncated, info = envs.step(key, state, action, params)

`reset`/`step`/`autoreset_step`/`batched_reset` are jitted; `reset_env`/`step_env` are the same
functions unjitted, to compose inside a caller's own `jit`/`vmap`/`scan`. Modules: `env_params`
(EnvParams), `disturbances`, `noise`, `rewards`, `observation`, `actuator`, `core`; curved rows:
`rows`, `row_params`, `row_core`; a whole field: `field` (geometry and planning),
`field_params`, `field_geometry`, `field_core` (HempHarvesterField-v2).
"""

from hemp_env.envs.core import (
    INFO_KEYS,
    TERMINATION_CAUSES,
    BatchedStep,
    EnvState,
    autoreset_step,
    batched_reset,
    reset,
    reset_env,
    split_keys,
    step,
    step_env,
)
from hemp_env.envs.env_params import EnvParams, make_env_params, stack_env_params

__all__ = [
    "INFO_KEYS",
    "TERMINATION_CAUSES",
    "BatchedStep",
    "EnvParams",
    "EnvState",
    "autoreset_step",
    "batched_reset",
    "make_env_params",
    "reset",
    "reset_env",
    "split_keys",
    "stack_env_params",
    "step",
    "step_env",
]
