"""Cost of the field: HempHarvesterField-v2's batched step against HempHarvesterCurved-v2's, in
one process.

The field step is the curved-row step (two projections, preview, row-frame errors) plus the
phase lookup, the phase's aggregate (stalk draft, drive speed), the bodies' outlines against
the boundary and the working area (40 points against each polygon's edges) and the ground
account (`hemp_env.envs.field.coverage`: the bar's sweep, the current pass's account).
Prints, per batch size, env-steps/s of the jitted `autoreset_step` of both cores (per-env
params broadcast, `params_batched=True`) and the time ratio field / curved (target <= 1.3),
and the same inside one jitted `lax.scan`; medians over rounds in which the runners take
turns. The field is planned first (once; not timed).

    python benchmarks/field_env_speed.py                     # rectangle, 32/256/1024 envs
    python benchmarks/field_env_speed.py --quick --field trapezoid
"""

from __future__ import annotations

import argparse
import os
import statistics
from typing import Any

from env_speed import Runner, batched_runner, timed_rounds
from row_env_speed import params_scan_runner


def params_of(kind: str, field: str) -> Any:
    """`typical` scenario params of the curved env (random rows) or the field env on `field`."""
    from hemp_env.envs.curved.params import make_row_env_params
    from hemp_env.envs.field.params import make_field_env_params

    if kind == "curved":
        return make_row_env_params("random", "typical")
    return make_field_env_params(field, "typical", passes=2)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes and rounds")
    parser.add_argument("--field", default="rectangle", help="shipped field or file")
    args = parser.parse_args()
    rounds = 3 if args.quick else 7
    sizes = (32, 1024) if args.quick else (32, 256, 1024)
    import jax

    params = {k: params_of(k, args.field) for k in ("curved", "field")}
    runners: dict[str, Runner] = {}
    compile_s: dict[str, float] = {}
    for n in sizes:
        calls = max(4, min(200, 8000 // n))
        for k, p in params.items():
            runners[f"{k}_{n}"], compile_s[f"{k}_{n}"] = batched_runner(p, n, calls, 0.3)
            runners[f"scan_{k}_{n}"] = params_scan_runner(p, n, calls)
    rates = timed_rounds(runners, rounds)

    def median(name: str) -> float:
        return statistics.median(rates[name])

    def time_ratio(name: str, base: str) -> float:
        return statistics.median(b / a for a, b in zip(rates[name], rates[base], strict=True))

    print(f"# HempHarvesterField-v2 ({args.field}) batched step against HempHarvesterCurved-v2 "
          f"({os.cpu_count()} CPUs, JAX {jax.__version__} on {jax.default_backend()}, load "
          f"average {os.getloadavg()[0]:.1f} at the end; medians of {rounds} rounds)")
    print()
    print("| envs | curved env-steps/s | field env-steps/s | field / curved time | target |")
    print("|---|---|---|---|---|")
    for n in sizes:
        for prefix, label in (("", ""), ("scan_", ", in one jitted scan")):
            print(f"| {n}{label} | {median(f'{prefix}curved_{n}'):,.0f} | "
                  f"{median(f'{prefix}field_{n}'):,.0f} | "
                  f"{time_ratio(f'{prefix}field_{n}', f'{prefix}curved_{n}'):.3f} | <= 1.3 |")
    print()
    print("compile (s): " + ", ".join(f"{k} {v:.1f}" for k, v in compile_s.items()))


if __name__ == "__main__":
    main()
