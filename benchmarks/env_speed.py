"""Speed of HempHarvester-v0 against Gymnasium's Pendulum-v1 and CartPole-v1, in one process.

Prints (medians over repeats; the machine may be shared):
- cold start: `gymnasium.make` + first `reset` + first `step` in a fresh interpreter (JAX
  import and JIT compile included), target < 5 s;
- single env through `gymnasium.make`: steps/s, as a ratio to Pendulum-v1 (target >= 1);
- the batched core (`env.autoreset_step`, jitted, same-step autoreset) at 1, 64, 1024 and 4096
  envs: env-steps/s, and at 1024 envs the ratio to single CartPole-v1 steps/s (target >= 3);
- the `make_vec` vector env and the SB3 adapter at 1024 envs (host transfer and infos included);
- where the time goes: the physics alone (4 RK4 substeps of `dynamics.state_derivative`) at the
  same batch sizes.

    python benchmarks/env_speed.py            # full run (a few minutes, mostly JIT compiles)
    python benchmarks/env_speed.py --quick    # fewer sizes and repeats
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

COLD_START = """
import time
start = time.perf_counter()
import gymnasium as gym
import numpy as np
import hemp_env
env = gym.make("hemp_env:HempHarvester-v0")
env.reset(seed=0)
env.step(np.zeros(1, np.float32))
print(time.perf_counter() - start)
"""


def cold_start(repeats: int) -> list[float]:
    """Seconds for make + reset + first step in fresh interpreters (run before JAX is imported
    here, so nothing is forked from a process that holds JAX threads)."""
    times = []
    for _ in range(repeats):
        result = subprocess.run([sys.executable, "-c", COLD_START], capture_output=True,
                                text=True, check=True)
        times.append(float(result.stdout.strip().splitlines()[-1]))
    return times


def gym_steps_per_second(env_id: str, steps: int, repeats: int, **kwargs) -> float:
    """Median steps/s of a `gymnasium.make` env under random actions (reset on episode end)."""
    import gymnasium as gym
    import numpy as np

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(256)]
    env.step(actions[0])  # compile / warm up
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for i in range(steps):
            _, _, terminated, truncated, _ = env.step(actions[i % 256])
            if terminated or truncated:
                env.reset()
        rates.append(steps / (time.perf_counter() - start))
    env.close()
    del np
    return statistics.median(rates)


def batched_core_rate(num_envs: int, calls: int, repeats: int) -> tuple[float, float]:
    """(env-steps/s of `env.autoreset_step`, compile seconds) at `num_envs` envs."""
    import jax
    import jax.numpy as jnp

    from hemp_env import env
    from hemp_env.env_params import make_env_params

    params = make_env_params("field")
    keys = jax.random.split(jax.random.key(0), num_envs)
    keys, _, state = env.batched_reset(keys, params)
    actions = jax.random.uniform(jax.random.key(1), (num_envs,), minval=-1.0, maxval=1.0)
    start = time.perf_counter()
    out = env.autoreset_step(keys, state, actions, params)
    jax.block_until_ready(out)
    compile_s = time.perf_counter() - start
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            out = env.autoreset_step(out.keys, out.state, actions, params)
        jax.block_until_ready(out.obs)
        rates.append(num_envs * calls / (time.perf_counter() - start))
    del jnp
    return statistics.median(rates), compile_s


def physics_rate(num_envs: int, calls: int, repeats: int) -> float:
    """env-steps/s of the physics alone: 4 RK4 substeps of state_derivative per env-step."""
    import jax
    import jax.numpy as jnp

    import hemp_env
    from hemp_env.dynamics import state_derivative
    from hemp_env.forces import FieldConditions
    from hemp_env.integrators import rk4_step

    p = hemp_env.AggregateParams.default()
    conditions = FieldConditions.nominal()

    def control_step(state, alpha):
        def substep(s, _):
            return rk4_step(lambda x: state_derivative(p, x, alpha, conditions), s, 0.025), None

        return jax.lax.scan(substep, state, None, length=4)[0]

    step = jax.jit(jax.vmap(control_step))
    state = jnp.tile(jnp.concatenate(hemp_env.straight_motion_state(1.54)), (num_envs, 1))
    alpha = jnp.full((num_envs,), 0.01)
    state = step(state, alpha).block_until_ready()
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            state = step(state, alpha)
        state.block_until_ready()
        rates.append(num_envs * calls / (time.perf_counter() - start))
    return statistics.median(rates)


def front_end_rate(kind: str, num_envs: int, calls: int, repeats: int) -> float:
    """env-steps/s of the `make_vec` vector env or the SB3 adapter (host side included)."""
    import gymnasium as gym
    import numpy as np

    if kind == "vector":
        venv = gym.make_vec("hemp_env:HempHarvester-v0", num_envs=num_envs,
                            vectorization_mode="vector_entry_point")
        venv.reset(seed=0)

        def step(a):
            venv.step(a)
    else:
        import torch

        torch.set_num_threads(1)
        from hemp_env.sb3_vec import HempHarvesterSB3VecEnv

        venv = HempHarvesterSB3VecEnv(num_envs=num_envs, seed=0)
        venv.reset()

        def step(a):
            venv.step_async(a)
            venv.step_wait()

    actions = np.random.default_rng(0).uniform(-1, 1, (num_envs, 1)).astype(np.float32)
    step(actions)
    rates = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            step(actions)
        rates.append(num_envs * calls / (time.perf_counter() - start))
    venv.close()
    return statistics.median(rates)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes and repeats")
    args = parser.parse_args()
    repeats = 3 if args.quick else 5
    sizes = (1, 1024) if args.quick else (1, 64, 1024, 4096)

    cold = cold_start(1 if args.quick else 3)
    import jax

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"# HempHarvester-v0 speed ({os.cpu_count()} CPUs, JAX {jax.__version__} on "
          f"{jax.default_backend()}, load average {load:.1f} at start; medians of {repeats})")
    print()
    pendulum = gym_steps_per_second("Pendulum-v1", 20000, repeats)
    cartpole = gym_steps_per_second("CartPole-v1", 20000, repeats)
    single = gym_steps_per_second("hemp_env:HempHarvester-v0", 2000, repeats)
    print("| measurement | value | target |")
    print("|---|---|---|")
    print(f"| cold start: make + reset + first step | {statistics.median(cold):.2f} s "
          f"(runs: {', '.join(f'{t:.2f}' for t in cold)}) | < 5 s |")
    print(f"| Pendulum-v1 (gymnasium.make) | {pendulum:,.0f} steps/s | |")
    print(f"| CartPole-v1 (gymnasium.make) | {cartpole:,.0f} steps/s | |")
    print(f"| HempHarvester-v0 single (gymnasium.make) | {single:,.0f} steps/s = "
          f"{single / pendulum:.3f} x Pendulum-v1 | >= 1 x |")
    core_rates = {}
    for n in sizes:
        calls = max(5, min(400, 20000 // n))
        rate, compile_s = batched_core_rate(n, calls, repeats)
        core_rates[n] = rate
        phys = physics_rate(n, calls, repeats)
        extra = f" = {rate / cartpole:.3f} x CartPole-v1" if n == 1024 else ""
        target = ">= 3 x" if n == 1024 else ""
        print(f"| batched core, {n} envs | {rate:,.0f} env-steps/s{extra} (compile "
              f"{compile_s:.1f} s; physics alone {phys:,.0f}) | {target} |")
    for kind in ("vector", "sb3"):
        rate = front_end_rate(kind, 1024, 10, repeats)
        name = "make_vec vector env" if kind == "vector" else "SB3 VecEnv adapter"
        print(f"| {name}, 1024 envs | {rate:,.0f} env-steps/s | |")


if __name__ == "__main__":
    main()
