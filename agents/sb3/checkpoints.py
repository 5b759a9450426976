"""Model files of a run folder: checkpoints, the final model and what `--resume` loads.

A checkpoint `checkpoints/ckpt_N_steps.zip` (N env steps; SB3 `CheckpointCallback` naming) comes
with `ckpt_vecnormalize_N_steps.pkl` and, for SAC/TD3, `ckpt_replay_buffer_N_steps.pkl`; the
final model `model.zip` with `vecnormalize.pkl` and `replay_buffer.pkl`.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from agents.common.runs import CHECKPOINTS, MODEL, VECNORMALIZE, read_config

REPLAY_BUFFER = "replay_buffer.pkl"
"""Replay buffer of a finished SAC/TD3 run (for `--resume`)."""


def latest_checkpoint(run_dir: Path) -> tuple[Path, int] | None:
    """(model path, step count) of the newest checkpoint or final model of a run; the final
    model wins a tie."""
    candidates: list[tuple[int, Path]] = []
    for path in (run_dir / CHECKPOINTS).glob("ckpt_*_steps.zip"):
        match = re.fullmatch(r"ckpt_(\d+)_steps", path.stem)
        if match:
            candidates.append((int(match.group(1)), path))
    config = read_config(run_dir)
    if (run_dir / MODEL).is_file():
        candidates.append((int(config.get("num_timesteps", 0)), run_dir / MODEL))
    if not candidates:
        return None
    steps, path = max(candidates, key=lambda c: (c[0], c[1].name == MODEL))
    return path, steps


def _checkpoint_file(model_path: Path, kind: str, final_name: str) -> Path:
    if model_path.parent.name == CHECKPOINTS:
        steps = model_path.stem.split("_")[1]
        return model_path.parent / f"ckpt_{kind}_{steps}_steps.pkl"
    return model_path.parent / final_name


def normalizer_path(model_path: Path) -> Path:
    """The VecNormalize statistics saved with a checkpoint or final model."""
    return _checkpoint_file(model_path, "vecnormalize", VECNORMALIZE)


def replay_buffer_path(model_path: Path) -> Path:
    """The replay buffer saved with a checkpoint or final model (it may not exist)."""
    return _checkpoint_file(model_path, "replay_buffer", REPLAY_BUFFER)


def save_checkpoint(model: Any, run_dir: Path) -> Path:
    """Save model, VecNormalize (and replay buffer) as a checkpoint named by the step count."""
    folder = run_dir / CHECKPOINTS
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"ckpt_{model.num_timesteps}_steps.zip"
    _save(model, path)
    return path


def save_final(model: Any, run_dir: Path) -> None:
    """Save model, VecNormalize (and replay buffer) as the run's final model."""
    _save(model, run_dir / MODEL)


def _save(model: Any, model_path: Path) -> None:
    model.save(str(model_path))
    env = model.get_vec_normalize_env()
    if env is not None:
        env.save(str(normalizer_path(model_path)))
    if getattr(model, "replay_buffer", None) is not None:
        model.save_replay_buffer(str(replay_buffer_path(model_path)))
