"""`python -m agents.oracle`: the foresight reference on held-out episodes, against LQI.

    python -m agents.oracle --scenario typical --episodes 50
    python -m agents.oracle --env-id HempHarvesterCurved-v2 --row random --episodes 50
    python -m agents.oracle --scenario typical --episodes 50 --duration 10

For each episode the command sequence is optimised with the whole future known
(`agents.evaluation.foresight`); the result estimates the best any controller could do.

`--duration S` optimises only the first S seconds of the same episodes (the same start and
disturbances). Every controller's squared header error over those seconds is at least that
optimum's, and the rest of the episode adds nothing negative, so any controller's header RMS
over the whole episode of T s is at least the optimum's RMS x sqrt(S / T): printed as the
bound, and stored as `whole_episode_bound_m`.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from pathlib import Path

from agents.common.cli import (
    HelpFormatter,
    add_episodes,
    add_out,
    add_progress,
    add_task,
    fail,
    task_row,
)
from agents.common.episodes import HELD_OUT_SEED
from agents.common.tasks import task_params
from agents.common.watchdog import watched
from agents.evaluation.foresight import ITERATIONS, SMOOTH_WEIGHT, foresight
from agents.evaluation.metrics import policy_metrics
from agents.evaluation.rollout import EpisodeBatch
from hemp_env.wrappers.vector import core_of


def _summary(batch: EpisodeBatch) -> dict[str, float | None]:
    """The header and steering figures of `batch`; None for a section without samples (after
    10 s when the episodes end by then)."""
    m = policy_metrics(batch)
    return {k: None if isinstance(m[k], float) and math.isnan(m[k]) else m[k]
            for k in ("header_rms_m", "header_rms_acquisition_m", "header_rms_tracking_m",
                      "steering_rate_rms_deg_s", "terminated")}


def _cm(value: float | None) -> str:
    return "n/a" if value is None else f"{value * 100:.2f}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m agents.oracle", description=__doc__,
                                     formatter_class=HelpFormatter)
    add_task(parser)
    add_episodes(parser, 50, HELD_OUT_SEED)
    parser.add_argument("--iterations", type=int, default=ITERATIONS,
                        help=f"optimiser iterations (default: {ITERATIONS})")
    parser.add_argument("--smooth-weight", type=float, default=SMOOTH_WEIGHT,
                        help=f"weight of the steering-rate term (default: {SMOOTH_WEIGHT})")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="optimise only the first S seconds of each episode and print the "
                             "bound it sets on the whole episode's header RMS (default: the "
                             "whole episode)")
    add_out(parser, None, "write foresight.json into this folder (default: none)")
    add_progress(parser)
    return parser


@watched("agents.oracle")
def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.episodes < 1 or args.iterations < 1:
            raise ValueError("--episodes and --iterations must be >= 1")
        row = task_row(args.env_id, args.row)
        params = task_params(args.env_id, args.scenario, row, aggregate=args.aggregate)
        full_duration = core_of(params).per_env(params).episode_duration
        if args.duration is not None:
            if not 0 < args.duration <= full_duration:
                raise ValueError(f"--duration must lie in (0, {full_duration:g}] s (the "
                                 f"task's episode), got {args.duration:g}")
            params = task_params(args.env_id, args.scenario, row, aggregate=args.aggregate,
                                 episode_duration=args.duration)
        seeds = list(range(args.episode_seed, args.episode_seed + args.episodes))

        def report(i: int, rms: float) -> None:
            if args.progress and i % 50 == 0:
                print(f"iteration {i:4d}: header RMS {rms * 100:.3f} cm", flush=True)

        warm, best, result = foresight(params, seeds, iterations=args.iterations,
                                       smooth_weight=args.smooth_weight, progress=report)
    except (ValueError, FileNotFoundError) as error:
        return fail(error)
    out = {"env_id": args.env_id, "scenario": args.scenario, "row": row,
           "aggregate": args.aggregate,
           "seeds": [seeds[0], seeds[-1]], "iterations": args.iterations,
           "seconds": result.seconds, "lqi": _summary(warm), "foresight": _summary(best)}
    if args.duration is not None:
        scale = math.sqrt(args.duration / full_duration)
        out.update(duration_s=args.duration, episode_duration_s=full_duration,
                   whole_episode_bound_m=out["foresight"]["header_rms_m"] * scale)
    for name in ("lqi", "foresight"):
        s = out[name]
        print(f"{name:10s} header RMS {_cm(s['header_rms_m'])} cm (first 10 s "
              f"{_cm(s['header_rms_acquisition_m'])}, after "
              f"{_cm(s['header_rms_tracking_m'])}), steering rate "
              f"{s['steering_rate_rms_deg_s']:.1f} deg/s, terminated {s['terminated']}")
    if args.duration is not None:
        print(f"bound: any controller's header RMS over the {full_duration:g} s episodes >= "
              f"{out['whole_episode_bound_m'] * 100:.3f} cm (the first {args.duration:g} s "
              f"alone)")
    if args.out is not None:
        Path(args.out).mkdir(parents=True, exist_ok=True)
        (Path(args.out) / "foresight.json").write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
