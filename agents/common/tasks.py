"""The env params of a task: env id, scenario, row and aggregate, for training and evaluation.

`task_params(env_id, scenario, row=..., row_seed=..., aggregate=..., field=..., passes=...,
**options)` gives the straight row's `EnvParams`, the curved row's `RowEnvParams` or the field
task's `FieldEnvParams`; training, the evaluation, the matrix and the foresight reference all build
their params here (the field env trains APG only). `held_out(params)` moves a row pool (random,
mixed) of training params to the held-out row pool of the final evaluation.
"""

from __future__ import annotations

from typing import Any

import hemp_env
from agents.common.episodes import HELD_OUT_ROW_SEED, TRAINING_ROW_SEED
from hemp_env import canonical_env_id
from hemp_env.envs.common.disturbances import SCENARIOS, TERMS, scenario_name
from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.curved.params import POOLS, RowEnvParams, make_row_env_params
from hemp_env.envs.field.params import DEFAULT_PASSES, make_field_env_params
from hemp_env.physics.params import AggregateParams

ENV_IDS = (hemp_env.ENV_ID, hemp_env.ROW_ENV_ID)
"""The env ids agents train and play on: the straight row, curved rows."""
FIELD_ENV_ID = hemp_env.FIELD_ENV_ID
"""The field task (evaluated: `agents.evaluate --env-id HempHarvesterField-v2 --field F`)."""
EVAL_ENV_IDS = (*ENV_IDS, FIELD_ENV_ID)
"""The env ids the evaluation and the matrix play on."""
TRAINING_ENV_IDS = EVAL_ENV_IDS
"""The env ids `train.py` takes: the field task with `--algo apg` only."""
DEFAULT_FIELD = "rectangle"
"""The field of HempHarvesterField-v2 when none is given."""


def start_perturbation(scenario: str, scale: float) -> dict[str, float]:
    """The `disturbance` overrides that scale the scenario's initial perturbation (the std of
    y1 (m), the body angles (rad) and the speed (m/s) at reset, `TERMS["initial_perturbation"]`)
    by `scale` >= 0; `ValueError` otherwise."""
    if not (scale >= 0.0 and scale < float("inf")):
        raise ValueError(f"the initial perturbation's scale must be finite and >= 0, got {scale}")
    preset = SCENARIOS[scenario_name(scenario)]
    return {name: scale * preset[name] for name in TERMS["initial_perturbation"]}


def task_params(env_id: str = ENV_IDS[0], scenario: str = "typical", row: str = "random",
                row_seed: int = HELD_OUT_ROW_SEED, aggregate: str | None = None,
                field: str | None = None, passes: int | None = DEFAULT_PASSES,
                guidance: str = "gnss", **options: Any) -> Any:
    """The straight row's `EnvParams` of the scenario (with `make_env_params` `options`), the curved
    row's `RowEnvParams` of them on `row` (random rows from the pool `row_seed`), or the field env's
    `FieldEnvParams` on `field` (a shipped name or file; `passes` per episode, None: the whole
    field; `guidance` what the header-error channel reads on passes, "gnss" or "edge");
    `aggregate` a parameter file (.toml/.json) of the machine. `ValueError` for an unknown env
    id or a field or guidance given for another task."""
    env_id = canonical_env_id(env_id)
    if env_id not in EVAL_ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; valid ids: {list(EVAL_ENV_IDS)}")
    if field is not None and env_id != FIELD_ENV_ID:
        raise ValueError(f"a field ({field}) needs --env-id {FIELD_ENV_ID}")
    if guidance != "gnss" and env_id != FIELD_ENV_ID:
        raise ValueError(f"--guidance {guidance} needs --env-id {FIELD_ENV_ID}")
    if aggregate is not None:
        options["aggregate"] = AggregateParams.load(aggregate)
    params = make_env_params(scenario, **options)
    if env_id == ENV_IDS[0]:
        return params
    if env_id == FIELD_ENV_ID:
        return make_field_env_params(DEFAULT_FIELD if field is None else field,
                                     env_params=params, passes=passes, guidance=guidance,
                                     auto_length=not any(k in options for k in (
                                         "episode_duration", "max_steps")))
    return make_row_env_params(row, env_params=params, row_seed=row_seed)


def training_params(env_id: str, scenario: str, row: str, **options: Any) -> Any:
    """`task_params` with random rows from the training pool."""
    return task_params(env_id, scenario, row, TRAINING_ROW_SEED, **options)


def held_out(params: Any) -> Any:
    """The params of final evaluations: a row pool's (random, mixed) held-out rows on curved rows,
    else `params` itself."""
    if isinstance(params, RowEnvParams) and params.source and params.source[0] in POOLS:
        return make_row_env_params(params.source[0], env_params=params.env,
                                   row_seed=HELD_OUT_ROW_SEED,
                                   pool_size=params.source[2], preview=params.preview)
    return params
