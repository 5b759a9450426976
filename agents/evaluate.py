"""`python -m agents.evaluate`: trained agents and classical controllers on the same held-out
episodes, with a report.

    python -m agents.evaluate                                  # shipped agents vs all baselines
    python -m agents.evaluate apg_field runs/ppo_seed0 lqi fixed:0 --episodes 50
    python -m agents.evaluate --env-id HempHarvesterCurved-v2 --row s_curve   # baselines on a row
    python -m agents.evaluate lqi mpc --env-id HempHarvesterField-v2 --field trapezoid --episodes 5
    python -m agents.evaluate lqi mypkg.control:MyController --aggregate my_machine.toml
    python -m agents.evaluate apg_field lqi mpc --gnss-faults      # through GNSS fix faults
    python -m agents.evaluate apg_field lqi mpc_of --terms-off sensor_noise   # perfect sensors
    python -m agents.evaluate --help

Policy specs: `agents.evaluation.policies` (a shipped agent's name, a run folder or model file,
`module:Class`, `NAME=SPEC`, `fixed:DEG`, `calibrated`, `lqr`, `lqi`, `lqi_tuned`, `mpc`,
`mpc_of`, `stanley`, `stanley_header`, `pure_pursuit`, `pure_pursuit_header`). The evaluation
itself and its outputs: `agents.evaluation.compare`. On HempHarvesterCurved-v2 (`--env-id
HempHarvesterCurved-v2 --row ROW`, ROW a built-in name such as `arc`, `arc:-60`, `s_curve`,
`clothoid`, `random`, or a .csv/.geojson row file) random rows come from the held-out row pool.
On HempHarvesterField-v2 (`--field FIELD`, a shipped field or a boundary file; `--passes N` per
episode, 0 the whole field) the report adds the field's metrics
(`agents.evaluation.field_metrics`).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from agents.common.cli import (
    HelpFormatter,
    add_episodes,
    add_gnss_faults,
    add_old_name,
    add_out,
    add_progress,
    add_task,
    fail,
    task_row,
)
from agents.common.episodes import HELD_OUT_ROW_SEED, HELD_OUT_SEED
from agents.common.tasks import DEFAULT_FIELD, ENV_IDS, FIELD_ENV_ID
from agents.common.watchdog import watched
from agents.evaluation.compare import evaluate_specs
from agents.evaluation.policies import BASELINE_SPECS, SHIPPED_NAMES, shipped_specs
from hemp_env.envs.common.disturbances import TERMS


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m agents.evaluate",
        description="Compare trained models and baselines on the same held-out episodes.",
        formatter_class=HelpFormatter)
    parser.add_argument("policies", nargs="*",
                        help=f"policy specs: a shipped agent ({', '.join(SHIPPED_NAMES)}), a "
                             "run folder or model file, module:Class (an importable class "
                             "built with the env params, or an object with SB3's predict), "
                             "NAME=SPEC to name one, fixed:DEG, calibrated, lqr, lqi, "
                             "lqi_tuned (gradient-tuned gains), mpc, mpc_of (offset-free), "
                             "stanley, stanley_header, pure_pursuit, pure_pursuit_header. "
                             "Default: the shipped agents of the env id and "
                             f"{', '.join(BASELINE_SPECS)}")
    add_task(parser, field=True)
    add_gnss_faults(parser)
    parser.add_argument("--row-seed", type=int, default=HELD_OUT_ROW_SEED,
                        help=f"{ENV_IDS[1]}: pool seed of the random rows")
    parser.add_argument("--terms-off", nargs="+", default=[], metavar="TERM",
                        help="switch these disturbance terms of the scenario off, to see where "
                             f"an error comes from: {', '.join(TERMS)} (default: none)")
    parser.add_argument("--initial-perturbation", type=float, default=1.0,
                        help="scale of the scenario's initial perturbation (the start offsets' "
                             "std; 2 or 3 probe how far from the row a controller recovers; "
                             "train.py's flag of the same name)")
    add_old_name(parser, "--start-scale", "--initial-perturbation", "initial_perturbation",
                 type=float)
    add_episodes(parser, 50, HELD_OUT_SEED)
    add_out(parser, "runs/evaluation", "output folder")
    parser.add_argument("--animate", nargs="*", default=None,
                        help="policy names to render as GIF (default: the first trained model "
                             "and the calibrated fixed angle)")
    add_progress(parser)
    return parser


@watched("agents.evaluate")
def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    specs = list(args.policies) or shipped_specs(args.env_id) + list(BASELINE_SPECS)
    try:
        if args.field is not None and args.env_id != FIELD_ENV_ID:
            raise ValueError(f"--field {args.field} needs --env-id {FIELD_ENV_ID}")
        print(task_line(args, specs), flush=True)
        cleared = clear_former_report(Path(args.out))
        if cleared:
            print(f"cleared {cleared} files of a former report in {args.out}/", flush=True)
        results = evaluate_specs(specs, args.scenario, args.episodes, args.episode_seed,
                                 args.out, args.animate, args.progress, args.env_id,
                                 task_row(args.env_id, args.row), args.row_seed,
                                 args.aggregate, args.gnss_faults, args.field,
                                 args.passes or None, args.terms_off,
                                 args.initial_perturbation, args.guidance)
    except (ValueError, FileNotFoundError) as err:
        return fail(err)
    if results.get("field_table"):  # the field task: what it cut and missed comes first
        print("field task: coverage, turns and terminations per policy\n")
        print(results["field_table"] + "\n")
    print(results["table"])
    print("\n" + results["section_table"])
    print(f"\nwrote {args.out}/ ({written_files(Path(args.out))}) in "
          f"{results['wall_time_s']:.0f} s")
    return 0


REPORT_SUFFIXES = (".md", ".json", ".csv", ".png", ".gif")
"""Files of a report (`agents.evaluation.compare.evaluate`) in its folder."""


def clear_former_report(out: Path) -> int:
    """Remove the report files (`REPORT_SUFFIXES`) a former evaluation left in `out`, so that
    no stale plot or GIF stays beside the new report; other files are kept. The count."""
    if not out.is_dir():
        return 0
    former = [p for p in out.iterdir() if p.is_file() and p.suffix in REPORT_SUFFIXES]
    for path in former:
        path.unlink()
    return len(former)


def written_files(out: Path) -> str:
    """The files of the report in `out`, as a short list (plots and GIFs counted)."""
    files = sorted(p.name for p in out.iterdir() if p.is_file()) if out.is_dir() else []
    named = [f for f in files if f.endswith((".md", ".json", ".csv"))]
    plots = sum(f.endswith(".png") for f in files)
    gifs = sum(f.endswith(".gif") for f in files)
    parts = [*named, *([f"{plots} plots"] if plots else []), *([f"{gifs} GIFs"] if gifs else [])]
    return ", ".join(parts) or "no files"


def task_line(args: argparse.Namespace, specs: Sequence[str]) -> str:
    """The evaluation's first line: its policies, task, scenario, row or field, faults and
    episodes."""
    where = (f", field {args.field or DEFAULT_FIELD}, {args.passes or 'all'} passes per episode, "
             f"guidance {args.guidance}"
             if args.env_id == FIELD_ENV_ID else
             f", row {task_row(args.env_id, args.row)}" if args.env_id != ENV_IDS[0] else "")
    names = [spec.split("=", 1)[0] for spec in specs]
    return (f"evaluating {len(names)} policies ({', '.join(names)}) on {args.env_id}, scenario "
            f"{args.scenario}{where}, GNSS faults {'on' if args.gnss_faults else 'off'}, "
            f"{args.episodes} held-out episodes from seed {args.episode_seed}")


if __name__ == "__main__":
    sys.exit(main())
