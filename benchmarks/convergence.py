"""Convergence study of the fixed-step RK4 integrator against DOP853 (rtol 1e-10), float64.

Two runs of 30 s: working motion (straight at 1.5 m/s, constant alpha = 2 deg) and start from
rest (alpha = pi/40, the paper's case). Prints the max position error (m) of C1 and max angle
error (rad) of beta1..beta4 for each step size, and the observed order of convergence.

    python benchmarks/convergence.py
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import hemp_env  # noqa: E402
from hemp_env.reference import reference_solution  # noqa: E402

DURATION = 30.0
STEPS = (0.04, 0.02, 0.01, 0.005, 0.0025)


def errors(p, alpha, q0, qd0, dt, reference_every):
    traj = hemp_env.simulate(p, alpha, DURATION, q0=q0, qd0=qd0, dt=dt)
    stride = int(round(reference_every / dt))
    q = np.asarray(traj.q)[::stride]
    return q


def main() -> None:
    p = hemp_env.AggregateParams.default()
    cases = {
        "working motion (1.5 m/s, alpha 2 deg)": (
            np.deg2rad(2.0), *hemp_env.straight_motion_state(1.5)),
        "from rest (alpha pi/40)": (np.pi / 40, np.zeros(6), np.zeros(6)),
    }
    sample_dt = 0.04
    t_eval = np.arange(int(round(DURATION / sample_dt)) + 1) * sample_dt
    print("| case | sim_dt (s) | max pos. error (m) | max angle error (rad) | order |")
    print("|---|---|---|---|---|")
    for name, (alpha, q0, qd0) in cases.items():
        ref = reference_solution(p, alpha, t_eval, np.asarray(q0), np.asarray(qd0))[:, :6]
        previous = None
        for dt in STEPS:
            q = errors(p, alpha, q0, qd0, dt, sample_dt)
            if not np.all(np.isfinite(q)):
                print(f"| {name} | {dt} | unstable | unstable | |")
                continue
            pos = float(np.max(np.linalg.norm(q[:, :2] - ref[:, :2], axis=1)))
            ang = float(np.max(np.abs(q[:, 2:] - ref[:, 2:])))
            order = "" if previous is None else f"{np.log2(previous / pos):.2f}"
            previous = pos
            print(f"| {name} | {dt} | {pos:.2e} | {ang:.2e} | {order} |")


if __name__ == "__main__":
    main()
