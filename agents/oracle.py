"""`python -m agents.oracle`: the foresight reference on held-out episodes, against LQI.

    python -m agents.oracle --scenario field --episodes 50
    python -m agents.oracle --env-id HempHarvester-v1 --row random --episodes 50

For each episode the command sequence is optimised with the whole future known
(`agents.evaluation.foresight`); the result estimates the best any controller could do.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

from agents.common.episodes import HELD_OUT_SEED
from agents.common.tasks import ENV_IDS, task_params
from agents.evaluation.foresight import ITERATIONS, SMOOTH_WEIGHT, foresight
from agents.evaluation.metrics import policy_metrics
from agents.evaluation.rollout import EpisodeBatch


def _summary(batch: EpisodeBatch) -> dict[str, float]:
    m = policy_metrics(batch)
    return {k: m[k] for k in ("header_rms_m", "header_rms_acquisition_m",
                              "header_rms_tracking_m", "steering_rate_rms_deg_s",
                              "terminated")}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m agents.oracle", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env-id", default=ENV_IDS[0], choices=ENV_IDS)
    parser.add_argument("--scenario", default="field")
    parser.add_argument("--row", default="random", help="v1 row (name or file)")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed", type=int, default=HELD_OUT_SEED, help="first episode seed")
    parser.add_argument("--iterations", type=int, default=ITERATIONS)
    parser.add_argument("--smooth-weight", type=float, default=SMOOTH_WEIGHT)
    parser.add_argument("--out", type=Path, default=None, help="write foresight.json here")
    args = parser.parse_args(argv)
    try:
        params = task_params(args.env_id, args.scenario, args.row)
        seeds = list(range(args.seed, args.seed + args.episodes))

        def report(i: int, rms: float) -> None:
            if i % 50 == 0:
                print(f"iteration {i:4d}: header RMS {rms * 100:.3f} cm", flush=True)

        warm, best, result = foresight(params, seeds, iterations=args.iterations,
                                       smooth_weight=args.smooth_weight, progress=report)
    except ValueError as error:
        parser.exit(2, f"error: {error}\n")
    out = {"env_id": args.env_id, "scenario": args.scenario, "row": args.row,
           "seeds": [seeds[0], seeds[-1]], "iterations": args.iterations,
           "seconds": result.seconds, "lqi": _summary(warm), "foresight": _summary(best)}
    for name in ("lqi", "foresight"):
        s = out[name]
        print(f"{name:10s} header RMS {s['header_rms_m'] * 100:.2f} cm (first 10 s "
              f"{s['header_rms_acquisition_m'] * 100:.2f}, after "
              f"{s['header_rms_tracking_m'] * 100:.2f}), steering rate "
              f"{s['steering_rate_rms_deg_s']:.1f} deg/s, terminated {s['terminated']}")
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "foresight.json").write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
