"""SB3 callbacks of a training run: periodic checkpoints and the held-out evaluation.

Frequencies are given in env steps; SB3 calls a callback once per VecEnv step, i.e. every
`n_envs` env steps.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

from agents.common.episodes import VALIDATION_SEED
from agents.common.runs import CHECKPOINTS
from agents.common.watchdog import beat

BEST_VECNORMALIZE = "best_vecnormalize.pkl"
"""VecNormalize statistics of the best model of the periodic evaluation."""


class StopOnRequest(BaseCallback):
    """Ends `learn` at the next env step once `request.requested` is set (Ctrl-C through
    `agents.training.experiment.StopRequest`): the signal handler only sets a flag, so no code
    inside `learn` can swallow the request as it could a KeyboardInterrupt."""

    def __init__(self, request: Any) -> None:
        super().__init__()
        self.request = request

    def _on_step(self) -> bool:
        beat()  # every env step is progress for the command's watchdog
        return not self.request.requested


class SaveNormalizer(BaseCallback):
    """Saves the model's VecNormalize statistics to `path` (run as `callback_on_new_best`)."""

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = path

    def _on_step(self) -> bool:
        env = self.model.get_vec_normalize_env()
        if env is not None:
            env.save(str(self.path))
        return True


class HeldOutEval(EvalCallback):
    """EvalCallback whose every evaluation replays the same validation seeds
    (`VALIDATION_SEED` + i)."""

    def _on_step(self) -> bool:
        if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
            self.eval_env.seed(VALIDATION_SEED)
        return super()._on_step()


def _calls(env_steps: int, n_envs: int) -> int:
    return max(env_steps // n_envs, 1)


def checkpoint_callback(run_dir: Path, every: int, n_envs: int, replay_buffer: bool,
                        vecnormalize: bool) -> CheckpointCallback:
    """Checkpoints `RUN_DIR/checkpoints/ckpt_N_steps.zip` every `every` env steps, with the
    replay buffer and VecNormalize statistics if asked."""
    return CheckpointCallback(save_freq=_calls(every, n_envs),
                              save_path=str(run_dir / CHECKPOINTS), name_prefix="ckpt",
                              save_replay_buffer=replay_buffer, save_vecnormalize=vecnormalize)


def held_out_eval_callback(eval_env: Any, run_dir: Path, every: int, n_envs: int,
                           episodes: int) -> HeldOutEval:
    """Deterministic evaluation on `episodes` held-out episodes every `every` env steps; the
    log goes to `RUN_DIR/evaluations.npz`, the best model to `RUN_DIR/best_model.zip` with its
    VecNormalize statistics in `RUN_DIR/best_vecnormalize.pkl`."""
    return HeldOutEval(eval_env, n_eval_episodes=episodes, eval_freq=_calls(every, n_envs),
                       log_path=str(run_dir), best_model_save_path=str(run_dir),
                       callback_on_new_best=SaveNormalizer(run_dir / BEST_VECNORMALIZE),
                       deterministic=True, verbose=1)
