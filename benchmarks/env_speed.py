"""Speed of HempHarvesterStraight-v2 against Gymnasium's Pendulum-v1 and CartPole-v1, in one
process.

Prints (medians; the machine may be shared, so every round times each runner once, in turn,
and the ratios are taken within a round before the median):
- cold start: `gymnasium.make` + first `reset` + first `step` in a fresh interpreter (JAX
  import and JIT compile included), target <= 4 s; and the same with JAX's persistent
  compilation cache switched on in an empty folder: the first process (which fills it) and a
  second one (which reads it);
- single env through `gymnasium.make`: steps/s and the ratio to Pendulum-v1 (target >= 0.40);
- the batched core (`env.autoreset_step`, jitted, same-step autoreset) at 1, 64, 1024 and 4096
  envs: env-steps/s (target at 1024 envs >= 300k), and the ratio to CartPole-v1 steps/s;
- the same with tyres without relaxation length and one RKC2 step per control period (the
  12-state model: what the relaxed tyres, the default, cost);
- the `make_vec` vector env and the SB3 adapter at 1024 envs (host transfer and infos included);
- where the time goes: the physics alone (the default integrator's step of
  `dynamics.state_derivative` per env-step, vmapped, parameters passed as arguments like in the
  env) at the same batch sizes, and XLA's cost analysis (FLOP and transcendentals per env-step)
  of `core.step` and of the batched `autoreset_step` at 1024 envs against a hand count.

    python benchmarks/env_speed.py            # full run (a few minutes, mostly JIT compiles)
    python benchmarks/env_speed.py --quick    # fewer sizes and rounds
    python benchmarks/env_speed.py --targets  # only the issue's figures: cold start, single env
                                              # / Pendulum-v1, core at 1024 envs, cost analysis
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from typing import Any

COLD_START = """
import sys
import time
start = time.perf_counter()
import gymnasium as gym
import jax
import numpy as np
if len(sys.argv) > 1:  # a persistent compilation cache folder
    jax.config.update("jax_compilation_cache_dir", sys.argv[1])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
import hemp_env
env = gym.make("hemp_env:HempHarvesterStraight-v2")
env.reset(seed=0)
env.step(np.zeros(1, np.float32))
print(time.perf_counter() - start)
"""

Runner = tuple[Callable[[], None], int]  # (one timed chunk of work, env-steps in it)


def cold_start(repeats: int, cache: str | None = None) -> list[float]:
    """Seconds for make + reset + first step in fresh interpreters (run before JAX is imported
    here, so nothing is forked from a process that holds JAX threads); `cache`: a persistent
    compilation cache folder for them."""
    times = []
    for _ in range(repeats):
        result = subprocess.run([sys.executable, "-c", COLD_START, *([cache] if cache else [])],
                                capture_output=True, text=True, check=True)
        times.append(float(result.stdout.strip().splitlines()[-1]))
    return times


def cached_cold_start() -> tuple[float, float]:
    """(first, second) process's cold start with a persistent compilation cache in a new empty
    folder: the first compiles and writes it, the second reads it."""
    with tempfile.TemporaryDirectory() as folder:
        return cold_start(1, folder)[0], cold_start(1, folder)[0]


def gym_runner(env_id: str, steps: int, **kwargs) -> Runner:
    """`steps` steps of a `gymnasium.make` env under random actions (reset on episode end)."""
    import gymnasium as gym

    env = gym.make(env_id, **kwargs)
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(256)]
    env.step(actions[0])  # compile / warm up

    def run() -> None:
        for i in range(steps):
            _, _, terminated, truncated, _ = env.step(actions[i % 256])
            if terminated or truncated:
                env.reset()

    return run, steps


LAG_FREE = {"integrator": "rkc2", "aggregate": {"relaxation_length": (0.0,) * 5}}
"""Env options of the lag-free tyre model, one RKC2 step per control period."""


def batched_setup(params: Any, num_envs: int) -> tuple[Any, Any, Any, Any]:
    """(core functions, params, key streams, state) of `num_envs` envs of the straight row's
    `EnvParams` or the curved row's `RowEnvParams`, as the front ends call the core: the per-env
    params broadcast to one copy per env (`params_batched=True`)."""
    import jax

    from hemp_env.wrappers.vector import core_of

    kind = core_of(params)
    per_env = jax.tree_util.tree_map(lambda x: jax.numpy.broadcast_to(x, (num_envs, *x.shape)),
                                     kind.per_env(params))
    params = kind.assemble(per_env, kind.shared(params))
    keys, _, state = kind.batched_reset(jax.random.split(jax.random.key(0), num_envs), params,
                                        params_batched=True)
    return kind, params, keys, state


def batched_runner(params: Any, num_envs: int, calls: int, amplitude: float = 1.0
                   ) -> tuple[Runner, float]:
    """`calls` calls of the core's jitted `autoreset_step` at `num_envs` under uniform random
    commands in +-`amplitude`; and its compile time (s)."""
    import jax

    kind, params, keys, state = batched_setup(params, num_envs)
    actions = jax.random.uniform(jax.random.key(1), (num_envs,), minval=-amplitude,
                                 maxval=amplitude)
    start = time.perf_counter()
    box = [kind.autoreset_step(keys, state, actions, params, params_batched=True)]
    jax.block_until_ready(box[0])
    compile_s = time.perf_counter() - start

    def run() -> None:
        out = box[0]
        for _ in range(calls):
            out = kind.autoreset_step(out.keys, out.state, actions, params, params_batched=True)
        jax.block_until_ready(out.obs)
        box[0] = out

    return (run, num_envs * calls), compile_s


def core_runner(num_envs: int, calls: int, **options) -> tuple[Runner, float]:
    """`batched_runner` of the straight row (env `options` of `make_env_params`)."""
    from hemp_env.envs.common.env_params import make_env_params

    return batched_runner(make_env_params("typical", **options), num_envs, calls)


def physics_runner(num_envs: int, calls: int) -> Runner:
    """The physics alone: one default-integrator step of ctrl_dt per env-step, vmapped."""
    import jax
    import jax.numpy as jnp

    import hemp_env
    from hemp_env.envs.common.env_params import make_env_params
    from hemp_env.physics.dynamics import state_derivative, with_tyre_states
    from hemp_env.physics.forces import FieldConditions
    from hemp_env.physics.integrators import INTEGRATORS

    p = hemp_env.AggregateParams.default()
    conditions = FieldConditions.nominal()
    defaults = make_env_params("typical")
    stepper, dt = INTEGRATORS[defaults.integrator], defaults.sim_dt

    def control_step(params, field, state, alpha):
        def substep(s, _):
            return stepper(lambda x: state_derivative(params, x, alpha, field), s, dt), None

        return jax.lax.scan(substep, state, None, length=defaults.n_substeps)[0]

    # parameters and conditions are arguments (traced), as in the env: no constant folding
    step = jax.jit(jax.vmap(control_step, in_axes=(None, None, 0, 0)))
    alpha = jnp.full((num_envs,), 0.01)
    start = with_tyre_states(p, jnp.concatenate(hemp_env.straight_motion_state(1.54)), alpha[0])
    box = [jnp.tile(start, (num_envs, 1))]
    box[0] = step(p, conditions, box[0], alpha).block_until_ready()

    def run() -> None:
        state = box[0]
        for _ in range(calls):
            state = step(p, conditions, state, alpha)
        box[0] = state.block_until_ready()

    return run, num_envs * calls


def front_end_runner(kind: str, num_envs: int, calls: int) -> Runner:
    """The `make_vec` vector env or the SB3 adapter (host side and infos included)."""
    import gymnasium as gym
    import numpy as np

    if kind == "vector":
        venv = gym.make_vec("hemp_env:HempHarvesterStraight-v2", num_envs=num_envs,
                            vectorization_mode="vector_entry_point")
        venv.reset(seed=0)

        def step(a):
            venv.step(a)
    else:
        import torch

        torch.set_num_threads(1)
        from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv

        venv = HempHarvesterSB3VecEnv(num_envs=num_envs, seed=0)
        venv.reset()

        def step(a):
            venv.step_async(a)
            venv.step_wait()

    actions = np.random.default_rng(0).uniform(-1, 1, (num_envs, 1)).astype(np.float32)
    step(actions)

    def run() -> None:
        for _ in range(calls):
            step(actions)

    return run, num_envs * calls


HAND_COUNT_TRANSCENDENTALS = 4 * (8 + 2 + 5 + 5 + 16 + 4 + 1) + 48 + 40 + 6
"""Transcendentals one default env-step needs: per right-hand side (4 RK4 stages) sin/cos of 4
body angles and of the steered heading, 5 slip atans, 5 rolling-speed roots, 16 tanh
saturations (5 side forces, 5 rolling resistances, traction, 4 turning moments, stalk pull), 4
Cholesky roots and the actuator's tanh; the field conditions (32 cosines, 16 tanh of the patch
edges); 20 Box-Muller normals (40); 6 reward exponentials."""


def cost_analysis() -> dict[str, tuple[float, float]]:
    """(FLOP, transcendentals) per env-step from XLA's cost analysis of the compiled `core.step`
    (one env) and the batched `autoreset_step` at 1024 envs (both `lax.cond` branches of the
    autoreset are counted, though only one runs)."""
    import jax
    import jax.numpy as jnp

    from hemp_env.envs.common.env_params import make_env_params
    from hemp_env.envs.straight import core

    def counted(compiled: Any, per: int) -> tuple[float, float]:
        cost = compiled.cost_analysis()
        cost = cost[0] if isinstance(cost, list) else cost
        return cost["flops"] / per, cost.get("transcendentals", 0.0) / per

    params = make_env_params("typical")
    key = jax.random.key(0)
    _, state = core.reset(key, params)
    single = jax.jit(core.step_env).lower(key, state, jnp.asarray(0.0), params).compile()
    kind, batched_params, keys, batched_state = batched_setup(params, 1024)
    batched = jax.jit(kind.autoreset_step, static_argnames=("params_batched",)).lower(
        keys, batched_state, jnp.zeros(1024), batched_params, params_batched=True).compile()
    return {"core.step": counted(single, 1), "autoreset_step, 1024 envs": counted(batched, 1024)}


def timed_rounds(runners: dict[str, Runner], rounds: int) -> dict[str, list[float]]:
    """Rates (units/s) of every runner in every round, the runners taking turns."""
    rates: dict[str, list[float]] = {name: [] for name in runners}
    for _ in range(rounds):
        for name, (run, units) in runners.items():
            start = time.perf_counter()
            run()
            rates[name].append(units / (time.perf_counter() - start))
    return rates


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer sizes and rounds")
    parser.add_argument("--targets", action="store_true",
                        help="only cold start, single env, core at 1024 envs, cost analysis")
    args = parser.parse_args()
    rounds = 3 if args.quick else 7
    sizes = (1024,) if args.targets else (1, 1024) if args.quick else (1, 64, 1024, 4096)

    cold = cold_start(1 if args.quick else 3)
    cached_first, cached_second = cached_cold_start()
    import jax

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    runners: dict[str, Runner] = {
        "pendulum": gym_runner("Pendulum-v1", 10000),
        "cartpole": gym_runner("CartPole-v1", 10000),
        "single": gym_runner("hemp_env:HempHarvesterStraight-v2", 500),
    }
    if not args.targets:
        runners["single_lag_free"] = gym_runner("hemp_env:HempHarvesterStraight-v2", 500,
                                                **LAG_FREE)
    compile_s = {}
    for n in sizes:
        calls = max(3, min(200, 4000 // n))
        runners[f"core{n}"], compile_s[n] = core_runner(n, calls)
        runners[f"physics{n}"] = physics_runner(n, calls)
    if not args.targets:
        runners["core1024_lag_free"], compile_s["lag_free"] = core_runner(1024, 4, **LAG_FREE)
        runners["vector"] = front_end_runner("vector", 1024, 4)
        runners["sb3"] = front_end_runner("sb3", 1024, 4)
    rates = timed_rounds(runners, rounds)
    costs = cost_analysis()

    def median(name: str) -> float:
        return statistics.median(rates[name])

    def ratio(name: str, base: str) -> float:
        return statistics.median(a / b for a, b in zip(rates[name], rates[base], strict=True))

    print(f"# HempHarvesterStraight-v2 speed ({os.cpu_count()} CPUs, JAX {jax.__version__} on "
          f"{jax.default_backend()}, load average {load:.1f} at start, "
          f"{os.getloadavg()[0]:.1f} at the end; medians of {rounds} rounds; default "
          "integrator unless stated)")
    print()
    print("| measurement | value | target |")
    print("|---|---|---|")
    print(f"| cold start: make + reset + first step | {statistics.median(cold):.2f} s "
          f"(runs: {', '.join(f'{t:.2f}' for t in cold)}) | <= 4 s |")
    print(f"| cold start with a persistent compilation cache (opt-in): first process, second "
          f"process | {cached_first:.2f} s, {cached_second:.2f} s | |")
    print(f"| Pendulum-v1, gymnasium.make | {median('pendulum'):,.0f} steps/s | |")
    print(f"| CartPole-v1, gymnasium.make | {median('cartpole'):,.0f} steps/s | |")
    print(f"| HempHarvesterStraight-v2 single, gymnasium.make | {median('single'):,.0f} steps/s = "
          f"{ratio('single', 'pendulum'):.3f} x Pendulum-v1 | >= 0.40 x |")
    for n in sizes:
        extra = (f" = {ratio(f'core{n}', 'cartpole'):.3f} x CartPole-v1" if n == 1024 else "")
        print(f"| batched core, {n} envs | {median(f'core{n}'):,.0f} env-steps/s{extra} "
              f"(compile {compile_s[n]:.1f} s; physics alone {median(f'physics{n}'):,.0f}) | "
              f"{'>= 300k' if n == 1024 else ''} |")
    for name, (flops, transcendentals) in costs.items():
        print(f"| XLA cost analysis, {name} | {flops:,.0f} FLOP, {transcendentals:,.0f} "
              f"transcendentals per env-step (hand count {HAND_COUNT_TRANSCENDENTALS}) | |")
    if args.targets:
        return
    print(f"| batched core, 1024 envs, lag-free tyres, RKC2 | "
          f"{median('core1024_lag_free'):,.0f} env-steps/s = "
          f"{ratio('core1024_lag_free', 'cartpole'):.3f} x CartPole-v1; default / lag-free "
          f"{ratio('core1024', 'core1024_lag_free'):.3f} (compile {compile_s['lag_free']:.1f} s)"
          " | |")
    print(f"| HempHarvesterStraight-v2 single, lag-free tyres, RKC2 | "
          f"{median('single_lag_free'):,.0f} "
          f"steps/s = {ratio('single_lag_free', 'pendulum'):.3f} x Pendulum-v1 | |")
    print(f"| make_vec vector env, 1024 envs | {median('vector'):,.0f} env-steps/s | |")
    print(f"| SB3 VecEnv adapter, 1024 envs | {median('sb3'):,.0f} env-steps/s | |")


if __name__ == "__main__":
    main()
