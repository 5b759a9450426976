"""Convergence study of the fixed-step integrators, float64.

1. `simulate` against DOP853 (rtol 1e-10): two runs of 30 s, working motion (straight at
   1.5 m/s, constant alpha = 2 deg) and start from rest (alpha = pi/40, the paper's case), each
   with the default relaxed tyres and with tyres without lag (`relaxation_length = 0`). Prints
   the max position error (m) of (x1, y1) and the max angle error (rad) of beta1..beta4 for
   each integrator and step size, and the observed order.
2. The env's closed loop: LQI (`agents.lqr.LQRPolicy`, the `lqi` baseline's weight) steers
   `--episodes` held-out `hard` episodes (seeds 1000000+, 60 s, parameter ranges at full
   spread) with the default step and with steps 2x, 4x and 10x finer, the same keys (field,
   soil force, sensor noise) in every run; prints per step the largest and median over the
   episodes of max_t |header error - header error at 10x finer| (mm), and the observed order.
   Target: default vs 10x finer <= 2 mm.

    python benchmarks/convergence.py [--episodes 32] [--skip-simulate]
"""

from __future__ import annotations

import argparse
import itertools
import sys
from pathlib import Path

import jax

jax.config.update("jax_enable_x64", True)

import numpy as np  # noqa: E402

import hemp_env  # noqa: E402
from hemp_env.physics.reference import reference_solution  # noqa: E402

DURATION = 30.0
SAMPLE_DT = 0.1
STUDY = {"rk4": (0.1, 0.05, 0.025, 0.02, 0.01, 0.005, 0.0025), "rkc2": (0.1, 0.05, 0.025)}


HELD_OUT_SEED = 1_000_000  # agents.evaluate.HELD_OUT_SEED
LQI_WEIGHT = 1.0  # agents.evaluate.LQI_WEIGHT
REFINEMENTS = (1, 2, 4, 10)


def lqi_policy(params):
    """The `lqi` baseline of `agents.evaluate` for `params`."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from agents.control.lqr import LQRPolicy

    return LQRPolicy(params, integral_weight=LQI_WEIGHT)


def closed_loop_header_errors(params, policy, episodes: int) -> np.ndarray:
    """Header errors (episodes, steps) m of `policy` on the held-out episodes of `params` (NaN
    after an episode ends); one batched `core.step` per control step, the policy on the host."""
    import jax.numpy as jnp

    from hemp_env.envs.straight import core

    seeds = HELD_OUT_SEED + np.arange(episodes)
    keys = jax.vmap(jax.random.key)(jnp.asarray(seeds))
    reset = jax.jit(jax.vmap(core.reset_env, in_axes=(0, None)))
    step = jax.jit(jax.vmap(core.step_env, in_axes=(0, 0, 0, None)))
    obs, state = reset(keys, params)
    steps = int(np.asarray(params.max_steps))
    step_keys = jax.vmap(lambda k: jax.random.split(k, steps))(
        jax.vmap(jax.random.fold_in, in_axes=(0, None))(keys, 1))
    errors = np.full((episodes, steps), np.nan)
    alive = np.ones(episodes, bool)
    memory, start = None, np.ones(episodes, bool)
    for t in range(steps):
        action, memory = policy.predict(np.asarray(obs), memory, episode_start=start)
        start = np.zeros(episodes, bool)
        obs, state, _, terminated, truncated, info = step(step_keys[:, t], state,
                                                          jnp.asarray(action[:, 0]), params)
        errors[alive, t] = np.asarray(info["header_error"])[alive]
        alive &= ~np.asarray(terminated | truncated)
    return errors


def closed_loop_study(episodes: int) -> None:
    """Section 2 of the module docstring."""
    from hemp_env.envs.common.env_params import make_env_params

    default = make_env_params("hard")
    policy = lqi_policy(default)  # one controller for every step size
    runs = {}
    for factor in REFINEMENTS:
        params = make_env_params("hard", integrator=default.integrator,
                                 sim_dt=default.sim_dt / factor)
        runs[factor] = closed_loop_header_errors(params, policy, episodes)
    finest = runs[REFINEMENTS[-1]]
    print()
    print(f"LQI closed loop, {episodes} held-out hard episodes (seeds {HELD_OUT_SEED}+), "
          f"{default.integrator}, default sim_dt {default.sim_dt} s; max_t |header error - "
          f"header error at sim_dt / {REFINEMENTS[-1]}| per episode (over the steps both ran):")
    print()
    print("| sim_dt (s) | worst episode (mm) | median episode (mm) | order (worst) |")
    print("|---|---|---|---|")
    previous = None
    for factor in REFINEMENTS[:-1]:
        both = np.isfinite(runs[factor]) & np.isfinite(finest)
        diff = np.where(both, np.abs(runs[factor] - finest), 0.0).max(axis=1) * 1e3
        worst = float(diff.max())
        dt = default.sim_dt / factor
        order = ("" if previous is None
                 else f"{np.log(previous[1] / worst) / np.log(previous[0] / dt):.2f}")
        previous = (dt, worst)
        print(f"| {dt:.4g} | {worst:.3f} | {float(np.median(diff)):.3f} | {order} |")
    rms = np.sqrt(np.nanmean(runs[1] ** 2, axis=1)) * 1e2
    ended = int(np.sum(~np.isfinite(runs[1][:, -1])))
    print()
    print(f"header RMS at the default step: mean {rms.mean():.3f} cm over the episodes; "
          f"{ended} of {episodes} ended early")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=32)
    parser.add_argument("--skip-simulate", action="store_true",
                        help="only the env's closed-loop study")
    args = parser.parse_args()
    if not args.skip_simulate:
        simulate_study()
    closed_loop_study(args.episodes)


def simulate_study() -> None:
    """Section 1 of the module docstring."""
    relaxed = hemp_env.AggregateParams.default()
    tyres = {"relaxed": relaxed, "lag-free": relaxed.replace(relaxation_length=(0.0,) * 5)}
    cases = {
        "working motion": (np.deg2rad(2.0), *hemp_env.straight_motion_state(1.5)),
        "from rest": (np.pi / 40, np.zeros(6), np.zeros(6)),
    }
    t_eval = np.arange(int(round(DURATION / SAMPLE_DT)) + 1) * SAMPLE_DT
    print("| case | tyres | integrator | sim_dt (s) | max position error (m) "
          "| max angle error (rad) | order |")
    print("|---|---|---|---|---|---|---|")
    for (name, (alpha, q0, qd0)), (tyre, p) in itertools.product(cases.items(), tyres.items()):
        ref = reference_solution(p, alpha, t_eval, np.asarray(q0), np.asarray(qd0))[:, :6]
        for integrator, steps in STUDY.items():
            previous = None  # (dt, position error) of the last stable step size
            for dt in steps:
                traj = hemp_env.simulate(p, alpha, DURATION, q0=q0, qd0=qd0, dt=dt,
                                         integrator=integrator)
                q = np.asarray(traj.q)[:: int(round(SAMPLE_DT / dt))]
                if not np.all(np.isfinite(q)) or np.max(np.abs(q[:, 2:])) > 1e3:
                    print(f"| {name} | {tyre} | {integrator} | {dt} | unstable | unstable | |")
                    previous = None
                    continue
                pos = float(np.max(np.linalg.norm(q[:, :2] - ref[:, :2], axis=1)))
                ang = float(np.max(np.abs(q[:, 2:] - ref[:, 2:])))
                order = ("" if previous is None
                         else f"{np.log(previous[1] / pos) / np.log(previous[0] / dt):.2f}")
                previous = (dt, pos)
                print(f"| {name} | {tyre} | {integrator} | {dt} | {pos:.2e} | {ang:.2e} "
                      f"| {order} |")


if __name__ == "__main__":
    main()
