"""Right-hand side of the equations of motion: closed form (`chain`) against autodiff.

The autodiff form is the reference derivation: M = Hessian of T and h from `lagrangian`, the
point velocities and Q = J^T F by forward/reverse passes through `kinematics.force_points`,
an unrolled Cholesky solve. The closed form is `dynamics.state_derivative`. Both are vmapped
over N states (float32, default parameters); the two take turns in every round and the ratio is
taken within a round before the median. Prints the time per call, the ratio, the compile times
and the largest difference of the results.

    python benchmarks/rhs_speed.py
"""

from __future__ import annotations

import statistics
import time

import jax
import jax.numpy as jnp

import hemp_env
from hemp_env.physics import lagrangian
from hemp_env.physics.dynamics import state_derivative
from hemp_env.physics.forces import FieldConditions, point_forces
from hemp_env.physics.kinematics import force_points
from hemp_env.physics.linalg import solve_spd


def autodiff_rhs(p, state, alpha, conditions):
    """d/dt (q, qd) (12,) with every term from autodiff, as before the closed form existed."""
    q, qd = state[:6], state[6:]

    def points(qq):
        return force_points(p, qq)

    _, velocity = jax.jvp(points, (q,), (qd,))
    forces, moments = point_forces(p, q, qd, velocity, alpha, conditions)
    _, pullback = jax.vjp(points, q)
    Q = pullback(forces)[0] + jnp.concatenate([jnp.zeros_like(moments[:2]), moments])
    qdd = solve_spd(lagrangian.mass_matrix(p, q), Q - lagrangian.bias_forces(p, q, qd))
    return jnp.concatenate([qd, qdd])


def main(rounds: int = 15) -> None:
    p = hemp_env.AggregateParams.default()
    conditions = FieldConditions.nominal()
    print("| envs | autodiff (us/call) | closed form (us/call) | speed-up | compile autodiff / "
          "closed (s) | max difference |")
    print("|---|---|---|---|---|---|")
    for n in (1, 1024):
        start = jnp.tile(jnp.concatenate(hemp_env.straight_motion_state(1.54)), (n, 1))
        states = start + 0.01 * jax.random.normal(jax.random.key(0), start.shape)
        alpha = jnp.full((n,), 0.01)
        compiled, compile_s = {}, {}
        for name, rhs in (("autodiff", autodiff_rhs), ("closed", state_derivative)):
            t0 = time.perf_counter()
            compiled[name] = jax.jit(jax.vmap(
                lambda x, a, rhs=rhs: rhs(p, x, a, conditions))).lower(states, alpha).compile()
            compile_s[name] = time.perf_counter() - t0
        difference = float(jnp.abs(compiled["autodiff"](states, alpha)
                                   - compiled["closed"](states, alpha)).max())
        calls = 2000 if n == 1 else 50
        times: dict[str, list[float]] = {name: [] for name in compiled}
        for _ in range(rounds):
            for name, f in compiled.items():
                t0 = time.perf_counter()
                for _ in range(calls):
                    out = f(states, alpha)
                out.block_until_ready()
                times[name].append((time.perf_counter() - t0) / calls * 1e6)
        ratio = statistics.median(a / c for a, c in zip(times["autodiff"], times["closed"],
                                                         strict=True))
        print(f"| {n} | {statistics.median(times['autodiff']):.1f} | "
              f"{statistics.median(times['closed']):.1f} | {ratio:.2f}x | "
              f"{compile_s['autodiff']:.2f} / {compile_s['closed']:.2f} | {difference:.1e} |")


if __name__ == "__main__":
    main()
