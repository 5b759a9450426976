"""Compute time of the MPC baseline per control step, pinned to one CPU core.

`agents.control.mpc.MPCPolicy.predict` for one env (what a tractor's guidance computer runs every
`ctrl_dt` = 0.1 s: Kalman filter, the horizon's curvature, the jitted ADMM solve of the QP) on
straight and on random curved rows, the offset-free MPC (`mpc_of`) too, against the LQI law's
`predict` in the same run; medians over 300 calls after a warm-up. Real time needs well under
100 ms per step.

    python benchmarks/mpc_speed.py
"""

from __future__ import annotations

import os
import statistics
import time

if hasattr(os, "sched_setaffinity"):
    os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})  # one core, before JAX


def per_call_ms(policy, obs, calls: int = 300) -> float:
    """Median wall time (ms) of `policy.predict` on `obs`, its recurrent state carried."""
    state = None
    _, state = policy.predict(obs, state)  # compile
    times = []
    for _ in range(calls):
        start = time.perf_counter()
        _, state = policy.predict(obs, state)
        times.append(1000.0 * (time.perf_counter() - start))
    return statistics.median(times)


def main() -> None:
    import jax
    import numpy as np

    from agents.common.tasks import task_params
    from agents.control.lqr import LQRPolicy
    from agents.control.mpc import MPCPolicy

    print(f"# MPC compute per control step (1 env, {len(os.sched_getaffinity(0))} core, JAX "
          f"{jax.__version__} on {jax.default_backend()}; medians of 300 calls)")
    print()
    print("| env | MPC (ms) | offset-free MPC (ms) | LQI (ms) | MPC / LQI | real-time budget |")
    print("|---|---|---|---|---|---|")
    for env_id, row in (("HempHarvesterStraight-v2", "random"),
                        ("HempHarvesterCurved-v2", "random")):
        params = task_params(env_id, "typical", row)
        size = 17 if env_id == "HempHarvesterStraight-v2" else 24
        obs = np.zeros((1, size))
        obs[0, 13] = 1.54
        obs[0, 17:] = 0.01
        mpc = per_call_ms(MPCPolicy(params), obs)
        offset_free = per_call_ms(MPCPolicy(params, integral_weight=0.0, offset_free=True), obs)
        lqi = per_call_ms(LQRPolicy(params, integral_weight=1.0), obs)
        print(f"| {env_id} | {mpc:.2f} | {offset_free:.2f} | {lqi:.3f} | {mpc / lqi:.0f} | "
              f"100 ms |")


if __name__ == "__main__":
    main()
