"""`python -m agents.evaluate`: trained agents and classical controllers on the same held-out
episodes, with a report.

    python -m agents.evaluate                                  # shipped agents vs all baselines
    python -m agents.evaluate runs/ppo_seed0 lqr fixed:0 --episodes 50 --scenario field
    python -m agents.evaluate --env-id HempHarvester-v1 --row s_curve   # baselines on a row
    python -m agents.evaluate --help

Policy specs: `agents.evaluation.policies` (a run folder or model file, `NAME=PATH`,
`fixed:DEG`, `calibrated`, `lqr`, `lqi`, `mpc`, `stanley`, `stanley_header`, `pure_pursuit`,
`pure_pursuit_header`). The evaluation itself and its outputs: `agents.evaluation.compare`.
On HempHarvester-v1 (`--env-id HempHarvester-v1 --row ROW`, ROW a built-in name such as `arc`,
`arc:-60`, `s_curve`, `clothoid`, `random`, or a .csv/.geojson row file) random rows come from
the held-out row pool.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from agents.common.episodes import HELD_OUT_ROW_SEED, HELD_OUT_SEED
from agents.common.tasks import ENV_IDS
from agents.evaluation.compare import evaluate_specs
from agents.evaluation.policies import BASELINE_SPECS, shipped_specs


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
