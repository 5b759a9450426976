"""Every policy on the same held-out episodes: `evaluate` and its spec-level form.

    evaluate({"apg": load_trained_policy(run), "lqi": LQRPolicy(params, LQI_WEIGHT)}, params,
             range(HELD_OUT_SEED, HELD_OUT_SEED + 50), out_dir="runs/evaluation")
    evaluate_specs(["agents/pretrained/apg_field", "lqi", "mpc"], scenario="typical")

Every policy plays the episodes of the same seeds (`agents.common.episodes.HELD_OUT_SEED` +
0..N-1 by default, never used in training), so all meet the same disturbance realisations.
Outputs (`agents.evaluation.report`): `report.md` (Markdown tables and notes: the metrics, and
the header error per section as field reports give it), `metrics.json` (metrics, per-episode
values, seeds, settings, the section thresholds), `metrics.csv` (one row per policy, columns
`policy` + `agents.evaluation.metrics.METRIC_COLUMNS`), `lateral_error.png`, `trajectories.png`,
and `episode_<policy>.gif` for the policies chosen by `animate` (by default the first trained
model and the calibrated fixed angle). On HempHarvesterCurved-v2 the errors are in the row's frame
and distances are the header's arc length; `random` rows come from the held-out row pool.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.episodes import HELD_OUT_ROW_SEED, HELD_OUT_SEED, check_seeds
from agents.common.tasks import (
    DEFAULT_FIELD,
    ENV_IDS,
    FIELD_ENV_ID,
    start_perturbation,
    task_params,
)
from agents.evaluation.field_metrics import field_policy_metrics, field_task_table
from agents.evaluation.metrics import episode_metrics, policy_metrics
from agents.evaluation.policies import is_trained, resolve_policies
from agents.evaluation.report import markdown_table, section_table, write_outputs
from agents.evaluation.rollout import EpisodeBatch, Policy, run_episodes
from hemp_env.envs.curved.params import POOLS
from hemp_env.wrappers.vector import core_of

TASK_METRICS = {FIELD_ENV_ID: (field_policy_metrics, field_task_table,
                               "Field metrics (`agents.evaluation.field_metrics`):")}
"""Task id (`CoreFunctions.name`) -> (its metrics of one policy's `EpisodeBatch`, their Markdown
table over the policies, the table's title in the report): the metrics a task adds to
`policy_metrics`."""


def evaluate(policies: Mapping[str, Policy], params: Any, seeds: Sequence[int],
             out_dir: str | Path | None = None, animate: Sequence[str] | None = None,
             progress: bool = True, notes: Sequence[str] = ()) -> dict[str, Any]:
    """Run every policy on the episodes of `seeds` and (with `out_dir`) write all outputs.

    Args: policies (name -> policy with SB3's `predict`), params (`EnvParams` of the scenario),
    seeds (episode seeds, shared by all policies), out_dir (folder for the outputs; None: only
    return the results), animate (policy names to render as GIF; default the first trained
    model and the calibrated fixed angle, if present), progress (tqdm bar), notes (lines added
    to the report).
    Returns: {"metrics": {name: metrics}, "episodes": {name: per-episode values}, "batches":
    {name: EpisodeBatch}, "table": Markdown table, "section_table": the header error per section
    as field reports give it (Markdown), "field_table": on the field task its coverage, turns
    and terminations per policy (Markdown; else None), "seeds": [...], "wall_time_s": ...}.
    """
    if not policies:
        raise ValueError("evaluate needs at least one policy")
    seeds = check_seeds(seeds)
    start = time.perf_counter()
    batches: dict[str, EpisodeBatch] = {}
    kind = core_of(params)
    horizon = int(np.asarray(kind.per_env(params).max_steps))
    bar = _progress_bar(progress, len(policies) * horizon)
    try:
        for name, policy in policies.items():
            if bar is not None:
                bar.set_description(f"evaluating {name}")
            batch = run_episodes(policy, params, seeds,
                                 progress=None if bar is None else bar.update, kind=kind)
            if bar is not None:
                bar.update(horizon - int(batch.length.max()))
            batches[name] = batch
    finally:
        if bar is not None:
            bar.close()
    metrics = {name: policy_metrics(b) for name, b in batches.items()}
    task_metrics, task_table, task_title = TASK_METRICS.get(kind.name, (None, None, None))
    if task_metrics is not None:
        for name, b in batches.items():
            metrics[name].update(task_metrics(b))
        notes = [*notes, task_title, "", task_table(metrics), ""]
    results: dict[str, Any] = {
        "metrics": metrics,
        "episodes": {name: episode_metrics(b) for name, b in batches.items()},
        "batches": batches,
        "table": markdown_table(metrics),
        "section_table": section_table(metrics),
        "field_table": task_table(metrics) if task_table is not None else None,
        "seeds": seeds.tolist(),
        "wall_time_s": time.perf_counter() - start,
    }
    if out_dir is not None:
        if animate is None:
            animate = default_animated(policies)
        unknown = [a for a in animate if a not in policies]
        if unknown:
            raise ValueError(f"cannot animate {unknown}: not among the policies "
                             f"{list(policies)}")
        write_outputs(Path(out_dir), results, params, animate, notes, kind=kind)
    return results


def default_animated(policies: Mapping[str, Policy]) -> list[str]:
    """The first trained model and the calibrated fixed angle (those present)."""
    from agents.control.baselines import FixedAlpha

    chosen = [n for n, p in policies.items() if is_trained(p)][:1]
    chosen += [n for n, p in policies.items()
               if isinstance(p, FixedAlpha) and n.startswith("calibrated")][:1]
    return chosen


def _progress_bar(enabled: bool, total: int) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="step", leave=False, file=sys.stderr)


def evaluate_specs(specs: Sequence[str], scenario: str = "typical", episodes: int = 50,
                   seed: int = HELD_OUT_SEED, out_dir: str | Path | None = None,
                   animate: Sequence[str] | None = None, progress: bool = True,
                   env_id: str = ENV_IDS[0], row: str = "random",
                   row_seed: int = HELD_OUT_ROW_SEED, aggregate: str | None = None,
                   gnss_faults: bool = False, field: str | None = None,
                   passes: int | None = 2, terms_off: Sequence[str] = (),
                   start_scale: float = 1.0, guidance: str = "gnss") -> dict[str, Any]:
    """`evaluate` for policy specs on `episodes` episodes of a named scenario (on curved rows: of a
    row, on the field task: of `field` with `passes` per episode, see
    `agents.common.tasks.task_params`; `aggregate` a machine's parameter file; `gnss_faults` the
    GNSS fix faults of `hemp_env.envs.common.gnss` over the scenario; `terms_off` disturbance terms
    of the scenario switched off, names of `hemp_env.envs.common.disturbances.TERMS`: the same seeds
    draw the same values of the terms left on; `guidance` the field task's, "gnss" or "edge");
    `start_scale` scales the scenario's initial
    perturbation (2: twice the std of the start offsets, to probe how far from the row a controller
    still recovers)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    start = {} if start_scale == 1.0 else {"disturbance": start_perturbation(scenario,
                                                                             start_scale)}
    # under faults the receiver's fix quality is observed: the classical controllers ride
    # through on dead reckoning (agents.control.fix_aware), agents without it get it dropped
    params = task_params(env_id, scenario, row, row_seed, aggregate, gnss_faults=gnss_faults,
                         observe_fix_quality=gnss_faults,
                         terms={name: False for name in terms_off}, **start,
                         **({"field": field, "passes": passes, "guidance": guidance}
                            if env_id == FIELD_ENV_ID else {}))
    policies = resolve_policies(specs, params)
    if env_id == FIELD_ENV_ID:
        notes = [f"{env_id} on field `{field or DEFAULT_FIELD}`, "
                 f"{passes or 'all'} passes per episode from a drawn pass, guidance "
                 f"{guidance}: errors in the route's frame."]
    else:
        notes = [] if env_id == ENV_IDS[0] else [
            f"{env_id} on row `{row}`" + (f" (pool seed {row_seed})" if row in POOLS
                                          else "") + ": errors in the row's frame."]
    if start_scale != 1.0:
        notes.append(f"The scenario's initial perturbation scaled by {start_scale:g}.")
    if gnss_faults:
        notes.append("GNSS fix faults on (`gnss_faults`: RTK float periods, outages, latency "
                     "steps; docs/straight.md#gnss-faults).")
    return evaluate(policies, params, range(seed, seed + episodes), out_dir, animate,
                    progress, notes)
