"""Cost of the curved row: HempHarvesterCurved-v2's batched step against the straight row's,
in one process.

The curved step is the straight step's physics plus two Frenet projections (header and C1, a
local search of `PROJECTION_WINDOW` samples either side of the last arc length), the curvature
preview and the row-frame errors; the rows are one shared table. Prints, per batch size,
env-steps/s of the jitted `autoreset_step` of both cores (as the front ends call them: per-env
params broadcast, `params_batched=True`) on the `random` row pool (256 rows) and on a single
`s_curve`, and the time ratio curved / straight (target <= 1.3); the same for steps inside one
jitted `lax.scan` (the compute alone, as JAX-native trainers run it) and through the SB3 VecEnv
adapter at 32 envs (what SB3 training steps: packing and host transfer included); medians over
rounds in which the runners take turns.

    python benchmarks/row_env_speed.py            # 32, 256 and 1024 envs, 7 rounds
    python benchmarks/row_env_speed.py --quick    # 32 and 1024 envs, 3 rounds
"""

from __future__ import annotations

import argparse
import os
import statistics
from typing import Any

from env_speed import Runner, batched_runner, batched_setup, timed_rounds


def row_params(row: str | None) -> Any:
    """`typical` params: the straight row's if `row` is None, else the curved row's on `row`."""
    from hemp_env.envs.common.env_params import make_env_params
    from hemp_env.envs.curved.params import make_row_env_params

    return make_env_params("typical") if row is None else make_row_env_params(row, "typical")


def scan_runner(num_envs: int, calls: int, row: str | None) -> Runner:
    """`calls` batched steps inside one jitted `lax.scan` (as JAX-native trainers run the env:
    no dispatch or output buffers per step; rewards summed), straight or curved on `row`."""
    return params_scan_runner(row_params(row), num_envs, calls)


def params_scan_runner(params: Any, num_envs: int, calls: int) -> Runner:
    """`calls` batched steps of the env of `params` inside one jitted `lax.scan`."""
    import jax

    from hemp_env.envs.common import batching

    kind, params, keys, state = batched_setup(params, num_envs)
    axes = kind.params_axes(params, True)
    actions = jax.random.uniform(jax.random.key(1), (num_envs,), minval=-0.3, maxval=0.3)

    @jax.jit
    def steps(keys, state):
        def one(carry, _):
            out = batching.batched_autoreset(kind.step_env, kind.reset_env, *carry, actions,
                                         params, axes)
            return (out.keys, out.state), out.reward.sum()

        carry, rewards = jax.lax.scan(one, (keys, state), None, length=calls)
        return carry, rewards.sum()

    box = [steps(keys, state)]
    jax.block_until_ready(box[0])

    def run() -> None:
        box[0] = steps(*box[0][0])
        jax.block_until_ready(box[0])

    return run, num_envs * calls


def adapter_runner(num_envs: int, calls: int, row: str | None) -> Runner:
    """`calls` steps of the SB3 VecEnv adapter (the training path: one jitted call, packing
    and host transfer per step) at `num_envs`, straight or curved on `row`."""
    import numpy as np

    from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv

    venv = HempHarvesterSB3VecEnv(num_envs=num_envs, row=row, seed=0)
    venv.reset()
    actions = np.zeros((num_envs, 1), np.float32)
    venv.step_async(actions)
    venv.step_wait()  # compile

    def run() -> None:
        for _ in range(calls):
            venv.step_async(actions)
            venv.step_wait()

    return run, num_envs * calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes and rounds")
    args = parser.parse_args()
    rounds = 3 if args.quick else 7
    sizes = (32, 1024) if args.quick else (32, 256, 1024)
    import jax

    runners: dict[str, Runner] = {}
    compile_s: dict[str, float] = {}
    for n in sizes:
        calls = max(4, min(200, 8000 // n))
        for label, row in (("straight", None), ("curved_random", "random"),
                           ("curved_s_curve", "s_curve")):
            name = f"{label}_{n}"
            runners[name], compile_s[name] = batched_runner(row_params(row), n, calls, 0.3)
    for label, row in (("sb3_straight", None), ("sb3_curved", "random")):
        runners[label] = adapter_runner(32, 100, row)
    for n in sizes:
        for label, row in (("scan_straight", None), ("scan_curved", "random")):
            runners[f"{label}_{n}"] = scan_runner(n, max(4, min(200, 8000 // n)), row)
    rates = timed_rounds(runners, rounds)

    def median(name: str) -> float:
        return statistics.median(rates[name])

    def time_ratio(name: str, base: str) -> float:
        return statistics.median(b / a for a, b in zip(rates[name], rates[base], strict=True))

    print(f"# HempHarvesterCurved-v2 batched step against the straight row ({os.cpu_count()} "
          f"CPUs, JAX {jax.__version__} on {jax.default_backend()}, load average "
          f"{os.getloadavg()[0]:.1f} at the end; medians of {rounds} rounds)")
    print()
    print("| envs | straight env-steps/s | curved random rows env-steps/s | curved / straight "
          "time | curved s_curve env-steps/s | curved / straight time | target |")
    print("|---|---|---|---|---|---|---|")
    for n in sizes:
        print(f"| {n} | {median(f'straight_{n}'):,.0f} | {median(f'curved_random_{n}'):,.0f} | "
              f"{time_ratio(f'curved_random_{n}', f'straight_{n}'):.3f} | "
              f"{median(f'curved_s_curve_{n}'):,.0f} | "
              f"{time_ratio(f'curved_s_curve_{n}', f'straight_{n}'):.3f} | <= 1.3 |")
    for n in sizes:
        print(f"| {n}, in one jitted scan | {median(f'scan_straight_{n}'):,.0f} | "
              f"{median(f'scan_curved_{n}'):,.0f} | "
              f"{time_ratio(f'scan_curved_{n}', f'scan_straight_{n}'):.3f} | | | <= 1.3 |")
    print(f"| 32, SB3 adapter (training path) | {median('sb3_straight'):,.0f} | "
          f"{median('sb3_curved'):,.0f} | {time_ratio('sb3_curved', 'sb3_straight'):.3f} "
          "| | | <= 1.3 |")
    print()
    print("compile (s): " + ", ".join(f"{k} {v:.1f}" for k, v in compile_s.items()))


if __name__ == "__main__":
    main()
