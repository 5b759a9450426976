"""The functional RL environment of HempHarvesterStraight-v2 (gymnax style, pure JAX).

    from hemp_env import envs
    params = envs.make_env_params("typical")
    obs, state = envs.reset(key, params)
    obs, state, reward, terminated, truncated, info = envs.step(key, state, action, params)

`reset`/`step`/`autoreset_step`/`batched_reset` are jitted; `reset_env`/`step_env` are the same
functions unjitted, to compose inside a caller's own `jit`/`vmap`/`scan`.

One subpackage per task over the shared stages, each importing only those below it:

- `field` (HempHarvesterField-v2): `params` (the planned route), `outlines` (the bodies'
  outlines against the field's polygons inside jit), `core`, and `planning` (host-side
  geometry: headland, passes, turns);
- `curved` (HempHarvesterCurved-v2): `geometry` (rows by arc length), `row_files` (CSV and
  GeoJSON rows), `projection` (the Frenet projection inside jit), `params`, `core`;
- `straight` (HempHarvesterStraight-v2): `core`, whose stages the other tasks reuse;
- `common`: `env_params` (`EnvParams`, every task's physics, scenario, reward and timing),
  `disturbances`, `noise`, `gnss`, `actuator`, `observation`, `rewards`; `batching` (the key
  protocol, same-step autoreset, `CoreFunctions`) and `jitted` (every task's jitted entry
  points).
"""

from hemp_env.envs.common.batching import BatchedStep, split_keys
from hemp_env.envs.common.env_params import EnvParams, make_env_params, stack_env_params
from hemp_env.envs.straight.core import (
    INFO_KEYS,
    TERMINATION_CAUSES,
    EnvState,
    autoreset_step,
    batched_reset,
    reset,
    reset_env,
    step,
    step_env,
)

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
