"""The evaluation matrix: every policy on every task, in one command and one report.

    python -m agents.matrix                                    # shipped agents + baselines
    python -m agents.matrix runs/my_run lqi mpc --episodes 20 --out runs/matrix
    python -m agents.matrix apg_field lqi --aggregate my_machine.toml   # your machine as well
    python -m agents.matrix lqi mpc --field trapezoid --tasks      # only the field task

Tasks (`TASKS`): HempHarvesterStraight-v2 `typical` and `hard`, HempHarvesterCurved-v2 `arc`,
`s_curve` and `random` (`typical`; random rows from the held-out pool), and the generalisation
aggregates of `agents/aggregates/` on the straight row's `typical` (a 5.7 t trailer, a 0.6 m longer
drawbar, 30 % softer tyres: parameter files no agent trains on; `--aggregate FILE` adds one more;
`--field F` adds HempHarvesterField-v2 on the field F, two passes per episode). Each task runs
`agents.evaluate` on the same held-out episodes (seeds `--episode-seed` + i, default 1000000 + i)
for every policy that fits it (a model of the straight row does not take the curved row's
observation: such a cell reads `n/a`) and keeps its full report in `OUT/<task>/`. `OUT/matrix.md`
and `OUT/matrix.json` hold header RMS over the whole episode, over the first 10 s (acquisition) and
after (tracking), and the terminated episodes, per policy and task. The classical baselines are
designed for each aggregate (they know the model); the learned agents are not.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.common.cli import HelpFormatter, add_episodes, add_out, add_progress, fail
from agents.common.episodes import HELD_OUT_SEED
from agents.common.tasks import ENV_IDS, FIELD_ENV_ID, task_params
from agents.common.watchdog import watched
from agents.evaluation.compare import evaluate
from agents.evaluation.policies import resolve_policies, shipped_specs
from agents.evaluation.report import CM

AGGREGATES = Path(__file__).resolve().parent / "aggregates"
"""Parameter files of the generalisation aggregates."""
TASKS: dict[str, dict[str, Any]] = {
    "straight_field": {"env_id": ENV_IDS[0], "scenario": "typical"},
    "straight_hard": {"env_id": ENV_IDS[0], "scenario": "hard"},
    "curved_arc": {"env_id": ENV_IDS[1], "scenario": "typical", "row": "arc"},
    "curved_s_curve": {"env_id": ENV_IDS[1], "scenario": "typical", "row": "s_curve"},
    "curved_random": {"env_id": ENV_IDS[1], "scenario": "typical", "row": "random"},
    **{f"straight_field_{f.stem}": {"env_id": ENV_IDS[0], "scenario": "typical",
                                    "aggregate": str(f)}
       for f in sorted(AGGREGATES.glob("*.toml"))},
}
"""Task name -> settings (keywords of `agents.common.tasks.task_params`)."""
DEFAULT_POLICIES = ("calibrated", "lqr", "lqi", "lqi_tuned", "mpc", "mpc_of", "stanley_header",
                    "pure_pursuit_header")
COLUMNS = (("header_rms_m", "header RMS"), ("header_rms_acquisition_m", "0-10 s"),
           ("header_rms_tracking_m", "after 10 s"), ("terminated", "terminated"),
           ("mean_return", "return"), ("steering_rate_rms_deg_s", "steering rate"))


def check_specs(specs: Sequence[str]) -> None:
    """Every spec must give a policy for the straight or the curved row (bad specs fail here, not
    per task)."""
    for spec in specs:
        try:
            resolve_policies([spec], task_params(ENV_IDS[0]))
        except ValueError:
            resolve_policies([spec], task_params(ENV_IDS[1], row="arc"))


def aggregate_task(path: str) -> dict[str, dict[str, Any]]:
    """The task of a machine's parameter file on the straight row's `typical`: {name: settings}."""
    if not Path(path).is_file():
        raise FileNotFoundError(f"aggregate file {path!r} does not exist")
    return {f"straight_field_{Path(path).stem}": {"env_id": ENV_IDS[0], "scenario": "typical",
                                            "aggregate": str(path)}}


def field_task(field: str) -> dict[str, dict[str, Any]]:
    """The field task of a shipped field or boundary file: {name: settings}."""
    name = Path(field).stem if Path(field).suffix else field
    return {f"field_{name}": {"env_id": FIELD_ENV_ID, "scenario": "typical", "field": field}}


def run_matrix(specs: Sequence[str], tasks: Sequence[str], episodes: int, out: Path,
               progress: bool = False, episode_seed: int = HELD_OUT_SEED,
               extra: dict[str, dict[str, Any]] | None = None) -> dict[str, dict[str, Any]]:
    """Evaluate the policy specs on the tasks (names of `TASKS` or of `extra`, more tasks'
    settings); metrics[task][policy] (None where the policy does not fit the task). Writes the
    per-task reports and matrix.md/json under `out`."""
    check_specs(specs)
    known = {**TASKS, **(extra or {})}
    results: dict[str, dict[str, Any]] = {}
    for name in tasks:
        params = task_params(**known[name])
        policies = {}
        for spec in specs:
            try:
                policies.update(resolve_policies([spec], params))
            except ValueError:
                continue  # e.g. a straight-row model on the curved row's observation
        seeds = range(episode_seed, episode_seed + episodes)
        report = evaluate(policies, params, seeds, out / name, animate=[], progress=progress)
        # one row for the calibrated angle, whatever angle each aggregate calibrates to
        results[name] = {("calibrated" if p.startswith("calibrated ") else p): m
                         for p, m in report["metrics"].items()}
    write_matrix(results, out, {name: known[name] for name in tasks})
    return results


def write_matrix(results: dict[str, dict[str, Any]], out: Path,
                 tasks: dict[str, dict[str, Any]] | None = None) -> None:
    policies = list(dict.fromkeys(p for metrics in results.values() for p in metrics))
    lines = ["# Evaluation matrix", "",
             "Header RMS (cm) over the whole episode / the first 10 s / after 10 s, and "
             "terminated episodes, on the same held-out episodes per task "
             "(`python -m agents.matrix`).", "",
             "| policy | " + " | ".join(results) + " |",
             "|---|" + "---|" * len(results)]
    for policy in policies:
        cells = []
        for metrics in results.values():
            m = metrics.get(policy)
            cells.append("n/a" if m is None else
                         f"{CM * m['header_rms_m']:.2f} / {CM * m['header_rms_acquisition_m']:.2f}"
                         f" / {CM * m['header_rms_tracking_m']:.2f} ({m['terminated']})")
        lines.append(f"| {policy} | " + " | ".join(cells) + " |")
    lines += ["", "Mean return under the task's reward / steering-rate RMS (deg/s), same "
              "episodes; the last row: the header RMS of the policy with the highest return "
              "over the lowest header RMS of the task (1 where the return ranks as the header "
              "error does).", "",
              "| policy | " + " | ".join(results) + " |", "|---|" + "---|" * len(results)]
    for policy in policies:
        cells = []
        for metrics in results.values():
            m = metrics.get(policy)
            cells.append("n/a" if m is None else
                         f"{m['mean_return']:.1f} / {m['steering_rate_rms_deg_s']:.1f}")
        lines.append(f"| {policy} | " + " | ".join(cells) + " |")
    leaders = [return_leader(metrics) for metrics in results.values()]
    lines.append("| highest return: its header RMS / the lowest | " + " | ".join(
        f"{name} {ratio:.3f}x" for name, ratio in leaders) + " |")
    out.mkdir(parents=True, exist_ok=True)
    (out / "matrix.md").write_text("\n".join(lines) + "\n")
    summary = {task: {p: {key: m[key] for key, _ in COLUMNS} for p, m in metrics.items()}
               for task, metrics in results.items()}
    (out / "matrix.json").write_text(json.dumps({"tasks": tasks or TASKS, "metrics": summary},
                                                indent=2) + "\n")


def return_leader(metrics: dict[str, Any]) -> tuple[str, float]:
    """(the policy with the highest mean return, its header RMS / the lowest header RMS) among
    the policies evaluated on a task (those that fit it)."""
    played = {p: m for p, m in metrics.items() if m is not None}
    leader = max(played, key=lambda p: played[p]["mean_return"])
    lowest = min(m["header_rms_m"] for m in played.values())
    return leader, played[leader]["header_rms_m"] / lowest


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m agents.matrix",
                                     description=__doc__.splitlines()[0],
                                     formatter_class=HelpFormatter)
    parser.add_argument("policies", nargs="*", help="policy specs of agents.evaluate "
                        f"(default: the shipped agents and {', '.join(DEFAULT_POLICIES)})")
    parser.add_argument("--tasks", nargs="*", default=list(TASKS), choices=list(TASKS),
                        help="tasks to run (default: all, and the --aggregate task)")
    parser.add_argument("--aggregate", default=None, metavar="FILE",
                        help="one more task: this machine's parameter file on "
                             f"{ENV_IDS[0]} field")
    parser.add_argument("--field", default=None, metavar="FIELD",
                        help=f"one more task: {FIELD_ENV_ID} on this shipped field or "
                             "boundary file (.geojson/.csv)")
    add_episodes(parser, 50, HELD_OUT_SEED)
    add_out(parser, "runs/matrix", "output folder")
    add_progress(parser)
    return parser


@watched("agents.matrix")
def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.episodes < 1:
        return fail("--episodes must be >= 1")
    specs = list(args.policies) or [*(s for e in ENV_IDS for s in shipped_specs(e)),
                                    *DEFAULT_POLICIES]
    try:
        extra = aggregate_task(args.aggregate) if args.aggregate else {}
        if args.field:
            extra.update(field_task(args.field))
        run_matrix(specs, [*args.tasks, *extra], args.episodes, Path(args.out),
                   args.progress, args.episode_seed, extra)
    except (ValueError, FileNotFoundError) as err:
        return fail(err)
    print((Path(args.out) / "matrix.md").read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
