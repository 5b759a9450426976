"""How a field controller's missed + double-cut ground grows with its own error.

    python scripts/field_error_scale.py random:21 lqi apg_whole_field mpc_of
    python scripts/field_error_scale.py random:21 lqi apg_whole_field --gnss-faults

Plays the policies (the first is the reference) on held-out two-pass episodes of a field and
prints, per policy, its missed + double-cut share of the episodes' planned ground (measured on
the ground, each pass against its neighbours' real cuts), the on-plan floor, the RMS of its
passes' cut edges from the plan along their bodies (`edge_deviations`), and the share had its
own deviations been scaled by s (`scaled_error_accounts`, s = 0 to 1). Then the error scale of
the reference at which its share is `--ratio` times its own: a controller whose error is the
reference's in shape reaches that ratio at that fraction of the reference's error; and, per
policy, the scale of the reference whose share equals the policy's.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from agents.common.episodes import HELD_OUT_SEED
from agents.common.tasks import task_params
from agents.evaluation.field_metrics import (
    edge_deviations,
    on_plan_accounts,
    scaled_error_accounts,
)
from agents.evaluation.policies import resolve_policies
from agents.evaluation.rollout import run_episodes
from hemp_env import FIELD_ENV_ID

SCALES = np.round(np.arange(0.0, 1.0001, 0.1), 2)
"""Error scales s of the printed curves."""


def share(accounts: np.ndarray) -> float:
    """Missed + double-cut share (%) of the planned ground of accounts (N, 5)."""
    return float(100.0 * np.sum(accounts[:, 2] + accounts[:, 3]) / np.sum(accounts[:, 0]))


def scale_at(curve: np.ndarray, value: float) -> float:
    """The error scale at which the curve (shares at `SCALES`, rising) reaches `value`, linear
    between the scales; NaN outside the curve."""
    if not curve[0] <= value <= curve[-1]:
        return float("nan")
    return float(np.interp(value, curve, SCALES))


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python scripts/field_error_scale.py",
                                     description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("field", help="a shipped field, a field file or random:SEED")
    parser.add_argument("policies", nargs="+", help="policies (the first is the reference)")
    parser.add_argument("--guidance", choices=("gnss", "edge"), default="gnss")
    parser.add_argument("--gnss-faults", action="store_true",
                        help="GNSS fix faults on, the fix quality observed")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--ratio", type=float, default=0.8)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    params = task_params(FIELD_ENV_ID, field=args.field, passes=2, guidance=args.guidance,
                         gnss_faults=args.gnss_faults, observe_fix_quality=args.gnss_faults)
    seeds = list(range(HELD_OUT_SEED, HELD_OUT_SEED + args.episodes))
    curves: dict[str, np.ndarray] = {}
    print(f"{args.field}, guidance {args.guidance}, GNSS faults "
          f"{'on' if args.gnss_faults else 'off'}, {args.episodes} held-out episodes")
    print("policy | share (%) | on-plan floor (%) | edge RMS (cm) | share at error scale "
          + " ".join(f"{s:.1f}" for s in SCALES))
    for name, policy in resolve_policies(args.policies, params).items():
        batch = run_episodes(policy, params, seeds)
        curve = np.asarray([share(scaled_error_accounts(batch, s)) for s in SCALES])
        curves[name] = curve
        rms = 100.0 * float(np.sqrt(np.mean(edge_deviations(batch) ** 2)))
        print(f"{name} | {curve[-1]:.3f} | {share(on_plan_accounts(batch)):.3f} | {rms:.2f} | "
              + " ".join(f"{v:.3f}" for v in curve), flush=True)
    reference, ref = next(iter(curves)), next(iter(curves.values()))
    print(f"\n{args.ratio:g}x {reference}'s share ({args.ratio * ref[-1]:.3f} %) at "
          f"{scale_at(ref, args.ratio * ref[-1]):.2f} of {reference}'s own error")
    for name, curve in curves.items():
        print(f"{name}: {curve[-1] / ref[-1]:.2f}x {reference}'s share, that of "
              f"{scale_at(ref, curve[-1]):.2f} of {reference}'s own error")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
