"""Evaluate trained models and baselines on the same held-out episodes of a scenario.

    python -m agents.evaluate                                  # shipped PPO vs all baselines
    python -m agents.evaluate runs/ppo_seed0 lqr fixed:0 --episodes 50 --scenario field
    python -m agents.evaluate --env-id HempHarvester-v1 --row s_curve   # baselines on a row
    python -m agents.evaluate --help

Python: `evaluate({"ppo": TrainedPolicy.load(run), "lqr": LQRPolicy(params)}, params, seeds)`
or `evaluate_specs(["runs/ppo_seed0", "lqr"], ...)`.

Every policy plays the episodes of the same seeds (`HELD_OUT_SEED` + 0..N-1 by default, never
used in training), so all meet the same disturbance realisations. Outputs in the output folder:
`report.md` (Markdown table and notes), `metrics.json` (metrics, per-episode values, seeds,
settings), `metrics.csv` (one row per policy, columns `policy` + `agents.metrics.METRIC_COLUMNS`),
`lateral_error.png` (header and tractor lateral error against distance, every episode of every
policy), `trajectories.png` (paths of the four bodies' mass centres and the header in the first
episode), and `episode_<policy>.gif` for the policies chosen by `animate` (by default the first
trained model and the calibrated fixed angle).

Policy specs (`POLICY_SPECS`): a run folder of either training backend or a model file in one
(SB3 .zip, JAX .npz; `name=PATH` names it), `fixed:DEG` (constant angle in degrees, e.g.
`fixed:0`), `calibrated`, `lqr`, `lqi`, `mpc` (`agents.mpc`), `stanley`, `stanley_header`,
`pure_pursuit`, `pure_pursuit_header`.

On HempHarvester-v1 (`--env-id HempHarvester-v1 --row ROW`, ROW a built-in name such as `arc`,
`arc:-60`, `s_curve`, `clothoid`, `random`, or a .csv/.geojson row file) the baselines follow
the row with their curvature feed-forward; `random` rows come from the held-out row pool
`HELD_OUT_ROW_SEED` (training uses pool 0). Errors are in the row's frame and distances are
the header's arc length.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.metrics import METRIC_COLUMNS, episode_metrics, policy_metrics
from agents.rollout import EpisodeBatch, Policy, check_seeds, run_episodes
from hemp_env.wrappers.vector import core_of

HELD_OUT_SEED = 1_000_000
"""First seed of the final evaluation episodes (training and its periodic evaluation use
seeds far below, see `agents.train`)."""
PRETRAINED_DIR = Path(__file__).resolve().parent / "pretrained"
"""The shipped run folders."""
PRETRAINED = PRETRAINED_DIR / "ppo_field"
"""The shipped PPO run folder."""
SHIPPED_AGENTS = {
    "HempHarvester-v0": {"apg_field": "apg_field", "apg_hard": "apg_hard", "ppo": "ppo_field"},
    "HempHarvester-v1": {"apg_v1": "apg_v1_random"},
}
"""Table name -> folder under `PRETRAINED_DIR` of the shipped agents of each env id: the
recommended agents (APG residuals on LQI, `agents.jaxrl.apg`: trained on `field`, on `hard`
and, for v1, on random rows) and the SB3 PPO."""
BASELINE_SPECS = ("fixed:0", "calibrated", "lqr", "lqi", "mpc", "stanley", "stanley_header",
                  "pure_pursuit", "pure_pursuit_header")
"""The baselines of the default comparison."""
POLICY_SPECS = ("fixed:DEG", "calibrated", "lqr", "lqi", "mpc", "stanley", "stanley_header",
                "pure_pursuit", "pure_pursuit_header", "RUN_DIR or MODEL.zip/.npz", "NAME=PATH")
HELD_OUT_ROW_SEED = 1_000_000
"""`row_seed` of the random-row pool of evaluations on HempHarvester-v1 (training: 0)."""
ENV_IDS = ("HempHarvester-v0", "HempHarvester-v1")
LQI_WEIGHT = 1.0
"""Weight of the header-error integral of the `lqi` baseline (see `agents.lqr.LQRWeights`)."""


def shipped_specs(env_id: str) -> list[str]:
    """`NAME=PATH` specs of the shipped agents of `env_id` (`SHIPPED_AGENTS`)."""
    return [f"{name}={PRETRAINED_DIR / folder}" for name, folder in SHIPPED_AGENTS[env_id].items()]


def make_baseline(spec: str, params: Any) -> Policy:
    """A baseline policy from its spec (see `POLICY_SPECS`); `ValueError` for unknown specs."""
    from agents import baselines
    from agents.lqr import LQRPolicy
    from agents.mpc import MPCPolicy
    from agents.row_reference import split_params

    env_params, _ = split_params(params)
    if spec.startswith("fixed:"):
        try:
            degrees = float(spec.split(":", 1)[1])
        except ValueError as err:
            raise ValueError(f"fixed steering angle spec {spec!r} must be fixed:DEGREES, e.g. "
                             f"fixed:0 or fixed:-0.7") from err
        return baselines.FixedAlpha(math.radians(degrees),
                                    float(np.asarray(env_params.aggregate.max_steering_angle)))
    factories: dict[str, Callable[[], Policy]] = {
        "calibrated": lambda: baselines.FixedAlpha.calibrated(env_params),
        "lqr": lambda: LQRPolicy(params),
        "lqi": lambda: LQRPolicy(params, integral_weight=LQI_WEIGHT),
        "mpc": lambda: MPCPolicy(params, integral_weight=LQI_WEIGHT),
        "stanley": lambda: baselines.Stanley(params, "tractor"),
        "stanley_header": lambda: baselines.Stanley(params, "header"),
        "pure_pursuit": lambda: baselines.PurePursuit(params, "tractor"),
        "pure_pursuit_header": lambda: baselines.PurePursuit(params, "header"),
    }
    if spec not in factories:
        raise ValueError(f"unknown policy {spec!r}: give a run folder or model .zip, or one of "
                         f"{list(POLICY_SPECS[:-2])}")
    return factories[spec]()


def baseline_label(spec: str) -> str:
    """Table name of a baseline spec (`fixed:0` -> `fixed 0.000 deg`)."""
    if spec.startswith("fixed:"):
        return f"fixed {float(spec.split(':', 1)[1]):.3f} deg"
    return spec


def resolve_policies(specs: Sequence[str], params: Any) -> dict[str, Policy]:
    """Policies by table name from specs; trained models are checked against `params`."""
    from agents.runs import load_trained_policy

    policies: dict[str, Policy] = {}
    for spec in specs:
        name, _, target = spec.rpartition("=")
        if not name:
            target = spec
        looks_like_path = ("/" in target or target.endswith((".zip", ".npz"))
                           or Path(target).exists())
        if looks_like_path:
            path = Path(target)
            if not path.exists():
                raise FileNotFoundError(f"policy {spec!r}: {str(path)!r} does not exist")
            label = name or (path.name if path.is_dir() else f"{path.parent.name}/{path.stem}")
            policies[label] = load_trained_policy(path, params)
        else:
            policy = make_baseline(target, params)
            if isinstance(policy, _fixed_type()) and target == "calibrated":
                label = name or f"calibrated {math.degrees(policy.alpha):.3f} deg"
            else:
                label = name or baseline_label(target)
            policies[label] = policy
    if len(policies) != len(specs):
        raise ValueError(f"policy names must be unique, got {list(specs)}")
    return policies


def _fixed_type() -> type:
    from agents.baselines import FixedAlpha

    return FixedAlpha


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
    {name: EpisodeBatch}, "table": Markdown table, "seeds": [...], "wall_time_s": ...}.
    """
    if not policies:
        raise ValueError("evaluate needs at least one policy")
    seeds = check_seeds(seeds)
    start = time.perf_counter()
    batches: dict[str, EpisodeBatch] = {}
    env_params = core_of(params).per_env(params)
    horizon = int(np.asarray(env_params.max_steps))
    bar = _progress_bar(progress, len(policies) * horizon)
    try:
        for name, policy in policies.items():
            if bar is not None:
                bar.set_description(f"evaluating {name}")
            batch = run_episodes(policy, params, seeds,
                                 progress=None if bar is None else bar.update)
            if bar is not None:
                bar.update(horizon - int(batch.length.max()))
            batches[name] = batch
    finally:
        if bar is not None:
            bar.close()
    metrics = {name: policy_metrics(b) for name, b in batches.items()}
    results: dict[str, Any] = {
        "metrics": metrics,
        "episodes": {name: episode_metrics(b) for name, b in batches.items()},
        "batches": batches,
        "table": markdown_table(metrics),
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
        write_outputs(Path(out_dir), results, params, animate, notes)
    return results


def default_animated(policies: Mapping[str, Policy]) -> list[str]:
    """The first trained model and the calibrated fixed angle (those present)."""
    from agents.baselines import FixedAlpha
    from agents.jaxrl.policy import JaxPolicy
    from agents.jaxrl.residual import ResidualPolicy
    from agents.runs import TrainedPolicy

    trained = TrainedPolicy | JaxPolicy | ResidualPolicy
    chosen = [n for n, p in policies.items() if isinstance(p, trained)][:1]
    chosen += [n for n, p in policies.items()
               if isinstance(p, FixedAlpha) and n.startswith("calibrated")][:1]
    return chosen


def _progress_bar(enabled: bool, total: int) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, unit="step", leave=False, file=sys.stderr)


_TABLE_COLUMNS = (
    ("policy", "policy", "{}"),
    ("header_rms_m", "header RMS (m)", "{:.4f}"),
    ("header_p95_m", "header p95 (m)", "{:.4f}"),
    ("header_max_m", "header max (m)", "{:.3f}"),
    ("header_rms_acquisition_m", "header RMS 0-10 s (m)", "{:.4f}"),
    ("header_rms_tracking_m", "header RMS after 10 s (m)", "{:.4f}"),
    ("tractor_rms_m", "tractor RMS (m)", "{:.4f}"),
    ("tractor_p95_m", "tractor p95 (m)", "{:.4f}"),
    ("tractor_max_m", "tractor max (m)", "{:.3f}"),
    ("heading_rms_deg", "heading RMS (deg)", "{:.3f}"),
    ("joint_rms_deg", "joint RMS (deg)", "{:.3f}"),
    ("yaw_rate_rms_deg_s", "yaw rate RMS (deg/s)", "{:.3f}"),
    ("steering_rate_rms_deg_s", "steering rate RMS (deg/s)", "{:.2f}"),
    ("terminated", "terminated", "{}"),
    ("mean_return", "mean return", "{:.1f}"),
    ("energy_kj_per_m", "energy (kJ/m)", "{:.3f}"),
)


def markdown_table(metrics: Mapping[str, Mapping[str, Any]]) -> str:
    """The metrics as a Markdown table (terminations with their causes)."""
    header = "| " + " | ".join(title for _, title, _ in _TABLE_COLUMNS) + " |"
    rule = "|" + "|".join("---" for _ in _TABLE_COLUMNS) + "|"
    rows = [header, rule]
    for name, m in metrics.items():
        cells = []
        for key, _, fmt in _TABLE_COLUMNS:
            if key == "policy":
                cells.append(name)
            elif key == "terminated":
                causes = m["termination_causes"]
                cells.append(f"{m['terminated']}" + (f" ({causes})" if causes else ""))
            else:
                cells.append(fmt.format(m[key]))
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows)


def comparison_notes(metrics: Mapping[str, Mapping[str, Any]]) -> list[str]:
    """Ratios of every policy's header RMS and energy to the calibrated fixed angle's."""
    reference = next((n for n in metrics if n.startswith("calibrated")), None)
    if reference is None:
        return []
    ref = metrics[reference]
    lines = [f"Relative to `{reference}` (header RMS {ref['header_rms_m']:.4f} m, energy "
             f"{ref['energy_kj_per_m']:.3f} kJ/m):", ""]
    for name, m in metrics.items():
        if name == reference:
            continue
        ratio = m["header_rms_m"] / ref["header_rms_m"]
        energy = 100.0 * (m["energy_kj_per_m"] / ref["energy_kj_per_m"] - 1.0)
        lines.append(f"- `{name}`: header RMS x{ratio:.3f}, traction energy per metre "
                     f"{energy:+.2f} %")
    return lines


def write_outputs(out_dir: Path, results: Mapping[str, Any], params: Any,
                  animate: Sequence[str], notes: Sequence[str] = ()) -> dict[str, Path]:
    """Write report.md, metrics.json, metrics.csv, the plots and the GIFs; returns the paths."""
    from agents import plots

    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = results["metrics"]
    batches = results["batches"]
    paths = {"report": out_dir / "report.md", "json": out_dir / "metrics.json",
             "csv": out_dir / "metrics.csv", "lateral_error": out_dir / "lateral_error.png",
             "trajectories": out_dir / "trajectories.png"}
    first = next(iter(batches.values()))
    params = core_of(params).per_env(params)
    scenario_terms = [t for t, on in params.disturbance.active_terms().items() if on]
    lines = [
        "# Evaluation", "",
        f"{first.n_episodes} episodes of {float(params.max_steps) * params.ctrl_dt:.0f} s, "
        f"seeds {results['seeds'][0]}..{results['seeds'][-1]} (the same for every policy); "
        f"disturbance terms on: {', '.join(scenario_terms) or 'none (nominal)'}.", "",
        results["table"], "",
        *comparison_notes(metrics), "",
        "Columns: see `agents.metrics` (header = header lateral error from the crop strip "
        "centre; tractor = y1 of the tractor mass centre; statistics pooled over all control "
        "steps of all episodes).", "",
        *notes,
    ]
    paths["report"].write_text("\n".join(lines).rstrip() + "\n")
    with paths["json"].open("w") as handle:
        json.dump({"seeds": results["seeds"], "n_episodes": first.n_episodes,
                   "episode_steps": int(np.asarray(params.max_steps)),
                   "ctrl_dt": params.ctrl_dt, "active_disturbances": scenario_terms,
                   "columns": list(METRIC_COLUMNS), "metrics": metrics,
                   "episodes": results["episodes"]}, handle, indent=2)
        handle.write("\n")
    with paths["csv"].open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["policy", *METRIC_COLUMNS])
        for name, m in metrics.items():
            writer.writerow([name, *(m[c] for c in METRIC_COLUMNS)])
    plots.lateral_error(batches, paths["lateral_error"])
    plots.trajectories(batches, paths["trajectories"])
    for name in animate:
        path = out_dir / f"episode_{_file_name(name)}.gif"
        plots.episode_gif(batches[name], 0, path, title=name)
        paths[f"gif:{name}"] = path
    return paths


def _file_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name).strip("_")


def evaluation_params(scenario: str = "field", env_id: str = ENV_IDS[0],
                      row: str = "random", row_seed: int = HELD_OUT_ROW_SEED) -> Any:
    """The params of an evaluation: v0's `EnvParams` of the scenario, or v1's `RowEnvParams`
    of the scenario on `row` (random rows from the pool `row_seed`)."""
    from hemp_env.envs.env_params import make_env_params
    from hemp_env.envs.row_params import make_row_env_params

    if env_id not in ENV_IDS:
        raise ValueError(f"unknown env id {env_id!r}; valid ids: {list(ENV_IDS)}")
    if env_id == ENV_IDS[0]:
        return make_env_params(scenario)
    return make_row_env_params(row, scenario, row_seed=row_seed)


def evaluate_specs(specs: Sequence[str], scenario: str = "field", episodes: int = 50,
                   seed: int = HELD_OUT_SEED, out_dir: str | Path | None = None,
                   animate: Sequence[str] | None = None, progress: bool = True,
                   env_id: str = ENV_IDS[0], row: str = "random",
                   row_seed: int = HELD_OUT_ROW_SEED) -> dict[str, Any]:
    """`evaluate` for policy specs on `episodes` episodes of a named scenario (on v1: of a
    row, see `evaluation_params`)."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    params = evaluation_params(scenario, env_id, row, row_seed)
    policies = resolve_policies(specs, params)
    notes = [] if env_id == ENV_IDS[0] else [
        f"HempHarvester-v1 on row `{row}`" + (f" (pool seed {row_seed})" if row == "random"
                                             else "") + ": errors in the row's frame."]
    return evaluate(policies, params, range(seed, seed + episodes), out_dir, animate,
                    progress, notes)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate",
        description="Compare trained models and baselines on the same held-out episodes.",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("policies", nargs="*",
                        help="policy specs: a run folder or model .zip (NAME=PATH to name it), "
                             "fixed:DEG, calibrated, lqr, lqi, mpc, stanley, stanley_header, "
                             "pure_pursuit, pure_pursuit_header. Default: the shipped agents "
                             f"of the env id and {', '.join(BASELINE_SPECS)}")
    parser.add_argument("--scenario", default="field",
                        help="env scenario: nominal, field or hard")
    parser.add_argument("--env-id", default=ENV_IDS[0], choices=ENV_IDS,
                        help="HempHarvester-v0 (straight row) or HempHarvester-v1 (curved rows)")
    parser.add_argument("--row", default="random",
                        help="v1 row: straight, arc[:R], s_curve[:R], clothoid[:R], random, or "
                             "a .csv/.geojson row file")
    parser.add_argument("--row-seed", type=int, default=HELD_OUT_ROW_SEED,
                        help="v1: pool seed of the random rows")
    parser.add_argument("--episodes", type=int, default=50, help="held-out episodes per policy")
    parser.add_argument("--seed", type=int, default=HELD_OUT_SEED,
                        help="seed of the first episode (episode i uses seed + i)")
    parser.add_argument("--out", default="runs/evaluation", help="output folder")
    parser.add_argument("--animate", nargs="*", default=None,
                        help="policy names to render as GIF (default: the first trained model "
                             "and the calibrated fixed angle)")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from agents.experiment import limit_threads

    limit_threads()
    specs = list(args.policies) or shipped_specs(args.env_id) + list(BASELINE_SPECS)
    try:
        results = evaluate_specs(specs, args.scenario, args.episodes, args.seed, args.out,
                                 args.animate, not args.no_progress, args.env_id, args.row,
                                 args.row_seed)
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(results["table"])
    print(f"\nwrote {args.out}/ (report.md, metrics.json, metrics.csv, plots, GIFs) in "
          f"{results['wall_time_s']:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
