"""Reproduction of the seed paper's Figs. 2-3: the aggregate starting from rest.

    python -m hemp_env.analysis.paper --out docs/img [--duration 10] [--params FILE]

Writes `fig2_xy_alpha_pi40.png` (x1, y1 vs t), `fig3_beta_alpha_pi40.png` (beta1..beta4 vs t)
for alpha = pi/40, the same pair for alpha = 0 (drift caused by the offset header), and prints
the start-up figures the paper states (settling time and travel, which beta grows fastest).
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from hemp_env.physics.params import AggregateParams
from hemp_env.physics.simulate import Trajectory, simulate

SETTLE_TOLERANCE = 0.02  # speed within 2 % of its final value counts as settled


@dataclass(frozen=True)
class StartUpSummary:
    """Start-up figures of one run (SI units; angles in degrees for reporting)."""

    alpha_deg: float
    final_speed: float  # m/s
    settle_time: float  # s, speed within SETTLE_TOLERANCE of final_speed from then on
    settle_distance: float  # m travelled by C1 until settle_time
    y1_at_settle: float  # m
    beta_final_deg: tuple[float, float, float, float]
    growth_order: tuple[int, int, int, int]  # body numbers sorted by |beta| at the end


def start_up_summary(traj: Trajectory) -> StartUpSummary:
    """Settling of the forward speed and the ordering of the body angles of a run from rest."""
    t = np.asarray(traj.t)
    speed = np.asarray(traj.speed)
    q = np.asarray(traj.q)
    final_speed = float(np.mean(speed[-max(len(speed) // 10, 1):]))
    outside = np.abs(speed - final_speed) > SETTLE_TOLERANCE * abs(final_speed)
    settle_index = int(np.flatnonzero(outside)[-1] + 1) if outside.any() else 0
    settle_index = min(settle_index, len(t) - 1)
    path = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q[:, :2], axis=0), axis=1))])
    beta_final = q[-1, 2:6]
    order = tuple(int(i) + 1 for i in np.argsort(-np.abs(beta_final)))
    return StartUpSummary(
        alpha_deg=float(np.degrees(np.asarray(traj.alpha)[0])),
        final_speed=final_speed,
        settle_time=float(t[settle_index]),
        settle_distance=float(path[settle_index]),
        y1_at_settle=float(q[settle_index, 1]),
        beta_final_deg=tuple(float(b) for b in np.degrees(beta_final)),
        growth_order=order,
    )


def plot_run(traj: Trajectory, title: str, out_dir: Path, tag: str) -> list[Path]:
    """Paper-style Fig. 2 (x1, y1 vs t) and Fig. 3 (beta1..beta4 vs t) PNGs; returns paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, q = np.asarray(traj.t), np.asarray(traj.q)
    out_dir.mkdir(parents=True, exist_ok=True)
    def save(ax, ylabel: str, heading: str, name: str) -> None:
        ax.set(xlabel="t, s", ylabel=ylabel, title=f"{heading}, {title}")
        ax.grid(alpha=0.3)
        ax.legend()
        paths.append(out_dir / name)
        ax.figure.tight_layout()
        ax.figure.savefig(paths[-1], dpi=110)
        plt.close(ax.figure)

    paths: list[Path] = []
    _, ax = plt.subplots(figsize=(6, 4))
    ax.plot(t, q[:, 0], label="1: $x_1$")
    ax.plot(t, q[:, 1], label="2: $y_1$")
    save(ax, "m", "Tractor mass centre", f"fig2_xy_{tag}.png")
    _, ax = plt.subplots(figsize=(6, 4))
    for i in range(4):
        ax.plot(t, np.degrees(q[:, 2 + i]), label=f"{i + 1}: $\\beta_{i + 1}$")
    save(ax, "deg", "Body angles", f"fig3_beta_{tag}.png")
    return paths


def reproduce(params: AggregateParams, out_dir: Path, duration: float = 10.0,
              plots: bool = True) -> dict[str, StartUpSummary]:
    """Run alpha = pi/40 and alpha = 0 from rest; write plots and a JSON summary."""
    runs = {"alpha_pi40": (np.pi / 40, "alpha = pi/40"), "alpha_0": (0.0, "alpha = 0")}
    summaries = {}
    for tag, (alpha, title) in runs.items():
        traj = simulate(params, alpha, duration)
        summaries[tag] = start_up_summary(traj)
        if plots:
            plot_run(traj, title, out_dir, tag)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "paper_summary.json").write_text(
        json.dumps({k: asdict(v) for k, v in summaries.items()}, indent=2))
    return summaries


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("paper_output"),
                        help="folder for the PNG plots and paper_summary.json")
    parser.add_argument("--duration", type=float, default=10.0, help="simulated time, s")
    parser.add_argument("--params", type=Path, default=None,
                        help="TOML/YAML parameter file (default: the KK-1.9 aggregate)")
    return parser


def main(argv: list[str] | None = None) -> None:
    args = build_parser().parse_args(argv)
    params = AggregateParams.load(args.params) if args.params else AggregateParams.default()
    for tag, s in reproduce(params, args.out, args.duration).items():
        print(f"{tag}: alpha {s.alpha_deg:.2f} deg, speed settles at {s.final_speed:.3f} m/s "
              f"after {s.settle_time:.2f} s and {s.settle_distance:.2f} m (y1 then "
              f"{s.y1_at_settle:+.3f} m); beta at {args.duration:g} s (deg): "
              + ", ".join(f"{b:+.2f}" for b in s.beta_final_deg)
              + f"; |beta| order: {s.growth_order}")
    print(f"plots written to {args.out}")


if __name__ == "__main__":
    main()
