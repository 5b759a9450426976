"""Agents for HempHarvester-v0: baselines, LQR, SB3 training and evaluation against them.

Modules: `baselines` (fixed and calibrated steering angle, Stanley, pure pursuit), `lqr` (trim,
linear model, LQR/LQI), `rollout` (batched episodes with the true states recorded), `metrics`,
`evaluate` (`python -m agents.evaluate`), `plots`, `runs` (run folders, loading trained models),
`tune_baselines` (gain search of the path trackers); training: `train` (the CLI, `python
train.py`), `experiment` (one run, start to report), `hyperparams` (files, overrides, safe
`policy_kwargs`), `callbacks`, `checkpoints`. Every policy
has SB3's `predict(observation, state, episode_start, deterministic)` signature.
"""

from agents.baselines import FixedAlpha, PurePursuit, Stanley, calibrated_alpha
from agents.lqr import LQRPolicy, linearise, straight_trim

__all__ = ["FixedAlpha", "LQRPolicy", "PurePursuit", "Stanley", "calibrated_alpha",
           "linearise", "straight_trim"]
