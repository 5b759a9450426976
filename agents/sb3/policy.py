"""A trained SB3 model as an evaluation policy, and torch's thread setting beside JAX.

`TrainedPolicy.load(path)` takes a run folder (its `model.zip`) or a model file inside one
(`best_model.zip`, a checkpoint), checks it against the env, and plays it with SB3's
`predict` on raw observations (normalised with the run's VecNormalize statistics).
"""

from __future__ import annotations

import contextlib
import pickle
from pathlib import Path
from typing import Any

import numpy as np

from agents.common import runs
from hemp_env.envs.common.env_params import EnvParams

_threads_set = False


def limit_threads(threads: int = 1, only_once: bool = False) -> None:
    """Keep torch to `threads` CPU threads: JAX's XLA runs the env on its own thread pool, and
    both competing for two cores makes training and evaluation several times slower. With
    `only_once`, nothing changes if this process has set it before (e.g. a training run's
    `--torch-threads`)."""
    global _threads_set
    if only_once and _threads_set:
        return
    import torch

    _threads_set = True
    torch.set_num_threads(threads)
    # the interop pool can be sized once per process, before any parallel work
    with contextlib.suppress(RuntimeError):
        torch.set_num_interop_threads(threads)


class TrainedPolicy:
    """A trained SB3 model with its VecNormalize observation statistics, as a batched policy.

    Load with `TrainedPolicy.load(path)`, path a run folder (its `model.zip`) or a model file
    inside one (e.g. `best_model.zip`, a checkpoint). `predict` normalises raw observations the
    way training saw them and returns deterministic actions.
    """

    def __init__(self, model: Any, normalizer: Any, config: dict[str, Any], path: Path) -> None:
        self.model = model
        self.normalizer = normalizer
        self.config = config
        self.path = path

    @classmethod
    def load(cls, path: str | Path, params: EnvParams | None = None,
             device: str = "cpu") -> TrainedPolicy:
        """Load and check against the env `params` (default: the run's own env params)."""
        from agents.sb3.algorithms import ALGORITHM_NAMES, algorithm_class

        limit_threads(only_once=True)
        path = Path(path)
        if path.is_dir() or path.suffix == ".zip":
            run_dir = runs.run_folder_of(path)
            model_path = path / runs.MODEL if path.is_dir() else path
        else:
            raise FileNotFoundError(f"{str(path)!r} is neither a run folder nor a model .zip")
        config = runs.read_config(run_dir)
        if not model_path.is_file():
            raise FileNotFoundError(f"model file {str(model_path)!r} not found")
        algo = config.get("algo")
        if algo not in ALGORITHM_NAMES:
            raise ValueError(f"{str(run_dir)!r}: unknown algorithm {algo!r} in {runs.CONFIG}; "
                             f"valid: {list(ALGORITHM_NAMES)}")
        if params is None:
            params = runs.load_env_params(run_dir)
        runs.check_identity(config.get("env", {}), params, f"model {str(model_path)!r}")
        model = algorithm_class(algo).load(str(model_path), device=device)
        residual = 2 if config.get("residual") else 0  # the LQI integral and command
        expected = (len(runs.observation_layout(params)) + residual,)
        if tuple(model.observation_space.shape) != expected:
            raise ValueError(f"model {str(model_path)!r} takes observations of shape "
                             f"{model.observation_space.shape}, the env gives {expected}")
        normalizer = load_normalizer(run_dir, model_path) if config.get("normalize") else None
        return cls(model, normalizer, config, model_path)

    def predict(self, observation: Any, state: Any = None, episode_start: Any = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        obs = np.asarray(observation, dtype=np.float32)
        if self.normalizer is not None:
            obs = self.normalizer.normalize_obs(obs)
        actions, state = self.model.predict(obs, state=state, episode_start=episode_start,
                                            deterministic=deterministic)
        return np.asarray(actions, dtype=np.float32).reshape(-1, 1), state




def load_normalizer(run_dir: Path, model_path: Path) -> Any:
    """The VecNormalize statistics saved next to `model_path` (checkpoint) or in the run."""
    candidates = [model_path.with_name(model_path.stem.replace("model", "vecnormalize")
                                       + ".pkl"),
                  model_path.parent / runs.VECNORMALIZE, run_dir / runs.VECNORMALIZE]
    if model_path.parent.name == runs.CHECKPOINTS:
        steps = model_path.stem.split("_")[-2] if model_path.stem.endswith("steps") else ""
        candidates.insert(0, model_path.parent / f"ckpt_vecnormalize_{steps}_steps.pkl")
    for candidate in candidates:
        if candidate.is_file():
            with candidate.open("rb") as handle:
                return pickle.load(handle)
    raise FileNotFoundError(f"VecNormalize statistics for {str(model_path)!r} not found "
                            f"(looked for {[str(c) for c in candidates]})")
