"""SB3 PPO on one HempHarvesterStraight-v2 env built the standard way, against Pendulum-v1, in
one process.

`stable_baselines3.common.env_util.make_vec_env(ENV, n_envs=1)` (as rl-zoo builds envs: it
passes `render_mode="rgb_array"` when the env supports it) wrapped in a `DummyVecEnv`; PPO
`MlpPolicy` with SB3's defaults except `n_steps` (one rollout per timed chunk). Every round
trains each env once, in turn, and the ratio hemp / Pendulum is taken within the round before
the median, so a shared, noisy machine affects both alike. Also prints where the time of one
hemp env step goes: the raw step through `gymnasium.make` (no render mode), with
`render_mode="rgb_array"` (no frame drawn), and inside SB3's `DummyVecEnv`.

    python benchmarks/sb3_single_env.py            # 5 rounds of 2048 steps per env
    python benchmarks/sb3_single_env.py --quick    # 3 rounds of 1024 steps
"""

from __future__ import annotations

import argparse
import statistics
import time

ENV_ID = "hemp_env:HempHarvesterStraight-v2"
TARGET_RATIO = 0.8


def make_model(env_id: str, n_steps: int, torch_threads: int):
    """PPO on `make_vec_env(env_id, n_envs=1)`, warmed up by one rollout and update."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(torch_threads)
    venv = make_vec_env(env_id, n_envs=1, seed=0)
    model = PPO("MlpPolicy", venv, n_steps=n_steps, batch_size=64, seed=0, device="cpu",
                verbose=0)
    model.learn(n_steps)  # compile, first rollout and update
    return model


def timed_learn(model, steps: int) -> float:
    """Env-steps/s of `model.learn(steps)` (rollouts and updates)."""
    start = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - start)


def median_step_us(step, steps: int) -> float:
    """Median over 5 rounds of the microseconds per call of `step()` (`steps` calls a round)."""
    step()
    times = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(steps):
            step()
        times.append((time.perf_counter() - start) / steps * 1e6)
    return statistics.median(times)


def gym_step(env):
    """One zero-action step of a Gymnasium env, resetting it at an episode end."""
    import numpy as np

    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, np.float32)

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    return step


def vec_step(venv):
    """One zero-action step of an SB3 VecEnv (it resets finished envs itself)."""
    import numpy as np

    venv.reset()
    action = np.zeros((venv.num_envs, *venv.action_space.shape), np.float32)
    return lambda: venv.step(action)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="3 rounds of 1024 steps")
    parser.add_argument("--torch-threads", type=int, default=1,
                        help="torch CPU threads (default 1, as train.py)")
    args = parser.parse_args()
    rounds, steps = (3, 1024) if args.quick else (5, 2048)

    import gymnasium as gym
    from stable_baselines3.common.env_util import make_vec_env

    import hemp_env  # noqa: F401  (registers the env id)

    print("where one hemp env step goes (median us per step):")
    raw = median_step_us(gym_step(gym.make(ENV_ID)), 2000)
    rgb = median_step_us(gym_step(gym.make(ENV_ID, render_mode="rgb_array")), 2000)
    dummy = median_step_us(vec_step(make_vec_env(ENV_ID, n_envs=1, seed=0)), 2000)
    pendulum = median_step_us(gym_step(gym.make("Pendulum-v1")), 2000)
    print(f"  gymnasium.make, no render mode      {raw:8.1f}")
    print(f"  gymnasium.make, render_mode=rgb_array {rgb:6.1f}  ({rgb / raw:.2f}x)")
    print(f"  make_vec_env DummyVecEnv step       {dummy:8.1f}  ({dummy / raw:.2f}x)")
    print(f"  Pendulum-v1 gymnasium.make          {pendulum:8.1f}")

    hemp = make_model(ENV_ID, steps, args.torch_threads)
    reference = make_model("Pendulum-v1", steps, args.torch_threads)
    hemp_rates, pendulum_rates, ratios = [], [], []
    for _ in range(rounds):
        h = timed_learn(hemp, steps)
        p = timed_learn(reference, steps)
        hemp_rates.append(h)
        pendulum_rates.append(p)
        ratios.append(h / p)
    ratio = statistics.median(ratios)
    print(f"\nSB3 PPO, one env from make_vec_env, {rounds} rounds of {steps} steps "
          f"(torch threads {args.torch_threads}):")
    print(f"  HempHarvesterStraight-v2  {statistics.median(hemp_rates):8.0f} steps/s (median)")
    print(f"  Pendulum-v1       {statistics.median(pendulum_rates):8.0f} steps/s (median)")
    print(f"  ratio hemp / Pendulum {ratio:.3f} (median of per-round ratios; target >= "
          f"{TARGET_RATIO}: {'met' if ratio >= TARGET_RATIO else 'missed'})")


if __name__ == "__main__":
    main()
