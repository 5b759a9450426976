"""Is the MPC's QP solved? Its plan against an exact interior-point solution on the QPs of real
episodes.

Plays `mpc` and `mpc_of` (`agents.control.mpc.MPCPolicy`, as the evaluation builds them, in the
evaluation's float32) on held-out episodes of `typical` and `hard`, records every control step's
QP and the plan the policy applied, and solves each QP again with Clarabel (interior point,
float64, tolerances 1e-12) with the rate and range bounds as the hard bounds they are. Prints,
per controller and scenario: the QPs, those where a bound binds at the optimum, the relative
cost gap (J(plan) - J*) / |J*| of the policy's plan (median, max, share <= 1e-6), its KKT
residual and ADMM iterations, and, on the binding QPs, the share that reaches 1e-6 within a cap
of k iterations from the same warm start.

    python benchmarks/mpc_optimality.py                # 8 episodes per scenario
    python benchmarks/mpc_optimality.py --episodes 50
    JAX_ENABLE_X64=1 python benchmarks/mpc_optimality.py   # float64
"""

from __future__ import annotations

import argparse

import numpy as np

CAPS = (10, 25, 50, 100, 200)
"""Iteration caps of the convergence measure on the binding QPs."""


def recording_policy(params, name: str, tolerance: float):
    """`mpc` or `mpc_of` whose every solve is recorded: (inputs, outputs) per control step."""
    from agents.control.lqr import LQI_WEIGHT
    from agents.control.mpc import MPCPolicy

    class Recording(MPCPolicy):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.record: list[tuple[tuple, tuple]] = []

        def solve(self, *inputs):
            outputs = tuple(np.asarray(a) for a in super().solve(*inputs))
            self.record.append((tuple(np.asarray(a) for a in inputs), outputs))
            return outputs

    if name == "mpc":
        return Recording(params, integral_weight=LQI_WEIGHT, tolerance=tolerance)
    return Recording(params, integral_weight=0.0, offset_free=True, tolerance=tolerance)


def measure(scenario: str, name: str, episodes: int, tolerance: float) -> dict:
    from agents.common.episodes import HELD_OUT_SEED
    from agents.common.tasks import task_params
    from agents.control.mpc import MPCPolicy
    from agents.control.qp_check import exact_qp, relative_gap
    from agents.evaluation.rollout import run_episodes

    params = task_params("HempHarvesterStraight-v2", scenario, "random")
    policy = recording_policy(params, name, tolerance)
    run_episodes(policy, params, list(range(HELD_OUT_SEED, HELD_OUT_SEED + episodes)))
    P, C = policy.hessian, policy.constraints
    gaps, residuals, iterations, binding = [], [], [], []
    for (z0, plan, duals, kappa, kappa_header, u_shift), (increments, _, residual, its) in (
            policy.record):
        q, constant, lower, upper = (np.asarray(a, np.float64) for a in policy.qp(
            z0, kappa, kappa_header, u_shift))
        for i in range(z0.shape[0]):
            optimum = exact_qp(P, q[i], C, lower[i], upper[i])
            active = np.minimum(np.abs(C @ optimum - lower[i]), np.abs(C @ optimum - upper[i]))
            gaps.append(relative_gap(P, q[i], constant[i], increments[i], optimum))
            residuals.append(float(residual[i]))
            iterations.append(int(its[i]))
            if np.any(active < 1e-9):
                binding.append((z0[i], plan[i], duals[i], kappa[i], kappa_header[i],
                                u_shift[i], q[i], constant[i], optimum))
    capped = {}
    for cap in CAPS:
        policy.iterations = cap
        reached = 0
        for z0, plan, duals, kappa, kappa_header, u_shift, q, constant, optimum in binding:
            # the policy's own solve, not the recording one
            increments = np.asarray(MPCPolicy.solve(
                policy, z0[None], plan[None], duals[None], kappa[None], kappa_header[None],
                u_shift[None])[0])[0]
            reached += relative_gap(P, q, constant, increments, optimum) <= 1e-6
        capped[cap] = reached / max(len(binding), 1)
    gaps_a = np.asarray(gaps)
    return {"qps": len(gaps), "binding": len(binding), "gap_median": float(np.median(gaps_a)),
            "gap_max": float(gaps_a.max()), "share_1e-6": float(np.mean(gaps_a <= 1e-6)),
            "residual_max": float(np.max(residuals)),
            "iterations_median": float(np.median(iterations)),
            "iterations_max": int(np.max(iterations)), "capped": capped}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=8, help="held-out episodes per case")
    parser.add_argument("--tolerance", type=float, default=None,
                        help="the MPC's ADMM tolerance (default: the policy's)")
    parser.add_argument("--scenarios", nargs="+", default=["typical", "hard"])
    args = parser.parse_args()
    import jax
    import jax.numpy as jnp

    from agents.control.mpc import TOLERANCE

    tolerance = (TOLERANCE[str(jnp.zeros(()).dtype)] if args.tolerance is None
                 else args.tolerance)
    precision = "float64" if jax.config.read("jax_enable_x64") else "float32"
    print(f"# MPC plans against the exact QP ({args.episodes} held-out episodes each, "
          f"{precision}, tolerance {tolerance:g})\n")
    caps = " | ".join(f"<= 1e-6 in {k} it" for k in CAPS)
    print(f"| controller | scenario | QPs | binding | gap median | gap max | share <= 1e-6 | "
          f"KKT residual max | iterations median / max | {caps} |")
    print("|---" * (9 + len(CAPS)) + "|")
    for scenario in args.scenarios:
        for name in ("mpc", "mpc_of"):
            m = measure(scenario, name, args.episodes, tolerance)
            shares = " | ".join(f"{m['capped'][k]:.3f}" for k in CAPS)
            print(f"| {name} | {scenario} | {m['qps']} | {m['binding']} | "
                  f"{m['gap_median']:.1e} | {m['gap_max']:.1e} | {m['share_1e-6']:.4f} | "
                  f"{m['residual_max']:.1e} | {m['iterations_median']:.0f} / "
                  f"{m['iterations_max']} | {shares} |", flush=True)


if __name__ == "__main__":
    main()
