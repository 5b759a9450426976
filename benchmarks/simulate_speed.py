"""Wall time of one jitted 30 s `simulate` run (float32, default CPU device).

Prints the first call (trace + compile + run) and the median of repeated runs for RK4 at the
default SIM_DT and for RKC2 at 0.1 s, plus a vmap over 64 parameter sets, and ratios between them.

    python benchmarks/simulate_speed.py [--repeats 20]
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np

import hemp_env


def timed(function, repeats: int) -> tuple[float, float]:
    """(first call seconds, median of `repeats` later calls in seconds)."""
    start = time.perf_counter()
    jax.block_until_ready(function())
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(function())
        times.append(time.perf_counter() - start)
    return first, float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    p = hemp_env.AggregateParams.default()
    q0, qd0 = hemp_env.straight_motion_state(1.5)
    sets = jax.tree.map(lambda x: jnp.stack([x] * 64), p)
    cases = {
        f"rk4, dt {hemp_env.SIM_DT} s (3000 steps)":
            lambda: hemp_env.simulate(p, 0.02, 30.0, q0=q0, qd0=qd0).q,
        "rkc2, dt 0.1 s (300 steps)":
            lambda: hemp_env.simulate(p, 0.02, 30.0, q0=q0, qd0=qd0, dt=0.1,
                                      integrator="rkc2").q,
        "rk4 vmap over 64 parameter sets":
            lambda: jax.vmap(lambda s: hemp_env.simulate(s, 0.02, 30.0, q0=q0, qd0=qd0).q)(sets),
    }
    results = {name: timed(run, args.repeats) for name, run in cases.items()}
    baseline = next(iter(results.values()))[1]
    print("| 30 s simulation | first call (s) | median (ms) | ratio to rk4 single |")
    print("|---|---|---|---|")
    for name, (first, median) in results.items():
        print(f"| {name} | {first:.2f} | {median * 1e3:.1f} | {median / baseline:.2f} |")


if __name__ == "__main__":
    main()
