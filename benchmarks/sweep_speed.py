"""Wall time of a 50 x 50 stability sweep as one vmapped call (float64, CPU).

Each of the 2500 points is trimmed (Newton), linearised (autodiff Jacobian), eigen-analysed and
followed for 150 m of travel to get every body's settling distance. Prints the first call
(trace + compile + run), the median of repeated calls (run only; the machine may be shared,
so the median is reported) and the time per point. Target: first call under 60 s.

    python benchmarks/sweep_speed.py [--n 50] [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from hemp_env import AggregateParams  # noqa: E402
from hemp_env.analysis.sensitivity import METRICS  # noqa: E402
from hemp_env.analysis.sweep import sweep_grid  # noqa: E402
from hemp_env.physics.operating_point import OperatingPoint  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=50, help="grid points per axis")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    p, op = AggregateParams.default(), OperatingPoint()
    x = np.linspace(2.4, 3.6, args.n)  # harvester_axle (m)
    y = np.linspace(2.4, 4.0, args.n)  # trailer_axle (m)

    def run(shift: float = 0.0):
        # chunk_size=None: all points in a single vmapped, jitted call
        return sweep_grid(p, op, "harvester_axle", x + shift, "trailer_axle", y,
                          chunk_size=None)

    start = time.perf_counter()
    first = run()
    first_s = time.perf_counter() - start
    repeats = []
    for k in range(args.repeats):
        start = time.perf_counter()
        run(1e-6 * (k + 1))  # new values, same compiled function
        repeats.append(time.perf_counter() - start)
    points = args.n * args.n
    median = statistics.median(repeats)
    decay = first.metrics[..., METRICS.index("decay_rate")]
    print(f"{args.n} x {args.n} sweep (harvester_axle x trailer_axle), {points} points, "
          f"one vmapped call, {os.cpu_count()} CPU cores, {jax.devices()[0].platform}")
    print(f"first call (trace + compile + run): {first_s:.1f} s "
          f"({'under' if first_s < 60 else 'OVER'} the 60 s target)")
    print(f"repeated call, median of {args.repeats}: {median:.2f} s "
          f"({1e3 * median / points:.2f} ms per point)")
    print(f"valid points {int(first.valid.sum())}/{points}; slowest decay rate "
          f"{np.nanmin(decay):.4f} .. {np.nanmax(decay):.4f} 1/s")


if __name__ == "__main__":
    main()
