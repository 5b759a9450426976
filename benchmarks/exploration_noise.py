"""What exploration noise on the command costs LQI, against what a learner can gain.

A stochastic SB3 policy explores with Gaussian noise on its action; a residual on LQI with
authority S puts std x S of noise on LQI's command. This plays LQI with white Gaussian noise of
each std on its command (the noise an exploring residual adds, before it has learned anything)
on held-out episodes of `typical` and prints the header RMS, the steering rate and the return of
the task reward, beside LQI's and the shipped APG agent's (the gain a learner can hope for):

    python benchmarks/exploration_noise.py --episodes 32

Noise that costs more than the gain buries the learning signal of the fine corrections that
separate the agents (docs/results.md, "SB3 learners on the task reward").
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from agents.common.episodes import HELD_OUT_SEED
from agents.common.tasks import task_params
from agents.control.lqr import LQI_WEIGHT, LQRPolicy
from agents.evaluation.metrics import policy_metrics
from agents.evaluation.policies import load_trained_policy
from agents.evaluation.rollout import run_episodes

STDS = (0.003, 0.01, 0.03, 0.11)
"""Command noise stds (command units): PPO's default log_std -1 at S = 0.3 is 0.11."""


class NoisyCommand:
    """`policy` with white Gaussian noise of `std` (command units) on its command, clipped."""

    def __init__(self, policy: Any, std: float, seed: int = 0) -> None:
        self.policy, self.std = policy, float(std)
        self.rng = np.random.default_rng(seed)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        action, state = self.policy.predict(observation, state, episode_start, deterministic)
        noise = self.std * self.rng.standard_normal(np.shape(action))
        return np.clip(action + noise, -1.0, 1.0).astype(np.float32), state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=32)
    args = parser.parse_args()
    params = task_params(scenario="typical")
    seeds = range(HELD_OUT_SEED, HELD_OUT_SEED + args.episodes)
    lqi = LQRPolicy(params, integral_weight=LQI_WEIGHT)
    rows = {"apg_field (the gain on offer)": load_trained_policy("apg_field", params),
            "lqi": lqi}
    rows.update({f"lqi + noise std {std:g}": NoisyCommand(lqi, std) for std in STDS})
    print("| policy | header RMS (cm) | steering rate RMS (deg/s) | return | return - LQI's |")
    print("|---|---|---|---|---|")
    base = None
    for name, policy in rows.items():
        m = policy_metrics(run_episodes(policy, params, seeds))
        base = m["mean_return"] if name == "lqi" else base
        delta = "" if base is None else f"{m['mean_return'] - base:+.1f}"
        print(f"| {name} | {100 * m['header_rms_m']:.2f} | {m['steering_rate_rms_deg_s']:.1f} | "
              f"{m['mean_return']:.1f} | {delta} |", flush=True)


if __name__ == "__main__":
    main()
