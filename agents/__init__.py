"""Agents for the hemp harvester envs: classical controllers, learners, training, evaluation.

Layers, each importing only those below it (import-linter contracts in pyproject.toml):

- commands: `train` (`python train.py`), `evaluate`, `matrix`, `tune`, `tune_baselines`,
  `export`, `oracle` (each `python -m agents.NAME`);
- `training` (the experiment skeleton and its trainers) | `deployment` (ONNX export);
- `evaluation` (rollouts, metrics, reports, policy specs and loading, the foresight reference);
- learners: `sb3` (stable-baselines3) | `jaxrl` (JAX PPO, APG) | `tuning` (the classical
  controllers' gains by gradient: `tuning.lqi`);
- `control` (LQR/LQI, MPC, Stanley, pure pursuit, fixed angle, the residual-on-LQI task;
  no learning code);
- `common` (seed ranges and the episode key protocol, task params, run folders,
  hyperparameter files).

Every policy has SB3's `predict(observation, state, episode_start, deterministic)` signature.
"""

from agents.control.baselines import FixedAlpha, PurePursuit, Stanley, calibrated_alpha
from agents.control.lqr import LQRPolicy, linearise, straight_trim

__all__ = ["FixedAlpha", "LQRPolicy", "PurePursuit", "Stanley", "calibrated_alpha",
           "linearise", "straight_trim"]
