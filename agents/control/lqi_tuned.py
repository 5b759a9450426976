"""The gradient-tuned LQI (the `lqi_tuned` baseline): LQI with shipped gain factors.

`python -m agents.tune_lqi` tunes, by gradient through the simulator on training episodes
(`agents.tuning.lqi`), elementwise factors f (14,) on the gain of the LQI design, and writes
them with the tuning's config, seeds and scores to `TUNED_GAINS` under one task name each
(`GAIN_TASKS`). The policy is `LQRPolicy(params, LQI_WEIGHT, gain_factors=f)`: LQI designed for
the aggregate and actuator of `params` (as every classical baseline is), its gain scaled by the
factors of the task that `gain_task(params)` names: `curved` on HempHarvesterCurved-v2, else the
straight task of the preset scenario nearest to the params' disturbances (`typical` or `hard`).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from agents.control.lqr import LQI_WEIGHT, LQRPolicy
from hemp_env.envs.common.disturbances import SCENARIOS
from hemp_env.envs.curved.params import RowEnvParams

TUNED_GAINS = Path(__file__).resolve().parent / "data" / "lqi_tuned.json"
"""The shipped gain factors: {"tasks": {task: {"gain_factors": [...], ...}}}."""
GAIN_TASKS = {"straight_field": "typical", "straight_hard": "hard", "curved": "typical"}
"""Task name -> the scenario it is tuned on (curved: HempHarvesterCurved-v2, random rows; the
task names of the shipped gains file, `straight_field` tuned on the `typical` scenario, known
as `field` when the gains were tuned)."""


def gain_task(params: Any) -> str:
    """The task whose factors `params` plays: `curved` on curved rows, else the straight task
    (`straight_field`, `straight_hard`) whose preset (`typical`, `hard`) is nearest to the
    disturbance amplitudes (relative distance over the fields both presets set)."""
    if isinstance(params, RowEnvParams):
        return "curved"
    d = params.disturbance
    typical, hard = SCENARIOS["typical"], SCENARIOS["hard"]
    distances = {}
    for task, scenario in GAIN_TASKS.items():
        if not task.startswith("straight_"):
            continue
        distances[task] = sum(
            (float(np.asarray(getattr(d, name))) - value) ** 2
            / max(typical[name], hard[name]) ** 2
            for name, value in SCENARIOS[scenario].items() if max(typical[name], hard[name]) > 0)
    return min(distances, key=distances.get)


def load_tuned(path: str | Path = TUNED_GAINS) -> dict[str, Any]:
    """The tuned gains file's tasks ({task: entry}); `ValueError` if missing or malformed."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"no tuned LQI gains at {str(path)!r}: run python -m agents.tune_lqi")
    tasks = json.loads(path.read_text()).get("tasks")
    if not isinstance(tasks, dict) or not tasks:
        raise ValueError(f"{str(path)!r} holds no tuned LQI tasks")
    return tasks


def tuned_lqi(params: Any, path: str | Path = TUNED_GAINS) -> LQRPolicy:
    """The `lqi_tuned` baseline of `params` (see the module docstring)."""
    tasks = load_tuned(path)
    task = gain_task(params)
    if task not in tasks:
        raise ValueError(f"{str(path)!r} has no tuned LQI gains for task {task!r}; it has "
                         f"{sorted(tasks)}")
    factors = np.asarray(tasks[task]["gain_factors"], np.float64)
    if not np.all(np.isfinite(factors)) or math.prod(factors.shape) == 0:
        raise ValueError(f"{str(path)!r}: task {task!r} has no finite gain factors")
    return LQRPolicy(params, integral_weight=LQI_WEIGHT, gain_factors=factors)
