"""The largest stable env step over the randomised parameter range, from the linear spectrum.

Draws aggregates as `hard` episodes do (parameter ranges at full spread, `range_spread` = 1),
adds the default machine and the corners of the ranges that stiffen the tyre modes (cornering
coefficients at the top of their range, relaxation lengths at the bottom, light bodies), and
scales the cornering stiffness of some draws up (x2, x5, x10: tyres stiffer than any range).
Each is trimmed straight at 0.5, 1.54 and 3 m/s, linearised (`hemp_env.analysis.linear`) and
`hemp_env.analysis.step_stability.largest_stable_step` bisects the step of RK4 and RKC2 on
its eigenvalues. Prints a row per case and the minimum per tyre-stiffness factor: the figures
`hemp_env.envs.common.env_params.MAX_SIM_DT` and `max_sim_dt` are derived from.

    python benchmarks/step_stability.py [--draws 32]
"""

from __future__ import annotations

import argparse
import dataclasses

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

from hemp_env.analysis.step_stability import step_stability_table  # noqa: E402
from hemp_env.envs.common.disturbances import episode_aggregate  # noqa: E402
from hemp_env.envs.common.env_params import make_env_params  # noqa: E402
from hemp_env.envs.straight.core import reset_state  # noqa: E402
from hemp_env.physics.params import AggregateParams  # noqa: E402

SPEEDS = (0.5, 1.54, 3.0)
STIFFER = (2.0, 5.0, 10.0)


def drawn_aggregates(draws: int) -> list[AggregateParams]:
    """`draws` aggregates of `hard` episodes (held-out seeds 1000000+)."""
    params = make_env_params("hard")
    out = []
    for seed in range(draws):
        state, _ = reset_state(jax.random.key(1_000_000 + seed), params)
        out.append(episode_aggregate(params.aggregate, params.disturbance, state.field, 0.0))
    return out


def stiff_corner() -> AggregateParams:
    """The default machine with the ranges' ends that make the tyre modes fastest."""
    ranges = AggregateParams.ranges()
    p = AggregateParams.default()
    return p.replace(cornering_coeff=ranges["cornering_coeff"][1],
                     relaxation_length=ranges["relaxation_length"][0],
                     m=ranges["m"][0], I=ranges["I"][0],
                     lateral_friction=ranges["lateral_friction"][1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=32)
    args = parser.parse_args()
    base = [AggregateParams.default(), stiff_corner(), *drawn_aggregates(args.draws)]
    labels = ["default", "stiff corner", *[f"hard {i}" for i in range(args.draws)]]
    cases: dict[float, list[tuple[str, AggregateParams]]] = {
        1.0: list(zip(labels, base, strict=True))}
    for factor in STIFFER:
        cases[factor] = [(label, dataclasses.replace(
            p, cornering_coeff=np.asarray(p.cornering_coeff) * factor))
            for label, p in zip(labels[:10], base[:10], strict=True)]
    print("| tyre stiffness | aggregate | speed (m/s) | fastest lambda (1/s) | max Re lambda "
          "| rk4 dt_max (s) | rkc2 dt_max (s) |")
    print("|---|---|---|---|---|---|---|")
    summary = []
    for factor, items in cases.items():
        rows = step_stability_table([p for _, p in items], SPEEDS)
        for row in rows:
            lam = row["fastest"]
            print(f"| x{factor:g} | {items[row['aggregate']][0]} | {row['speed']} "
                  f"| {lam.real:.1f}{lam.imag:+.1f}j | {row['max_real']:.3f} "
                  f"| {row['rk4']:.4f} | {row['rkc2']:.4f} |", flush=True)
        summary.append((factor, len(rows), min(r["rk4"] for r in rows),
                        min(r["rkc2"] for r in rows),
                        max(r["max_abs"] for r in rows),
                        {name: min(r[name] * np.sqrt(r["stiffness_ratio"]) for r in rows)
                         for name in ("rk4", "rkc2")}))
    print()
    print("| tyre stiffness | cases | largest abs(lambda) (1/s) | rk4 dt_max (s) "
          "| rkc2 dt_max (s) | rk4 min dt_max sqrt(C/sigma) | rkc2 min dt_max sqrt(C/sigma) |")
    print("|---|---|---|---|---|---|---|")
    for factor, count, rk4, rkc2, fastest, scaled in summary:
        print(f"| x{factor:g} | {count} of {len(cases[factor]) * len(SPEEDS)} trimmed "
              f"| {fastest:.1f} | {rk4:.4f} "
              f"| {rkc2:.4f} | {scaled['rk4']:.4f} | {scaled['rkc2']:.4f} |")
    overall = {name: min(row[5][name] for row in summary) for name in ("rk4", "rkc2")}
    print()
    print(f"step constant K = min dt_max sqrt(max C/sigma) over every case (s/sqrt(rad m)): "
          f"rk4 {overall['rk4']:.4f}, rkc2 {overall['rkc2']:.4f}")


if __name__ == "__main__":
    main()
