"""PPO settings of the JAX backend, read from the same hyperparameter files as the SB3 backend.

`PPOConfig.from_hyperparams(hp)` takes the entry of an env id in `agents/hyperparams/ppo.yml`
(rl-zoo format, see `agents.common.hyperparams`): the keys SB3's PPO takes that this implementation
has (`JAX_PPO_KEYS`), `n_timesteps`, `n_envs`, `policy: MlpPolicy` and `normalize`. A key that
SB3 takes but this backend does not implement (e.g. `use_sde`, `clip_range_vf`, `target_kl`)
is a `ValueError` naming it, so that a file never trains something else than it says.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from agents.common.hyperparams import (
    ACTIVATION_NAMES,
    class_name,
    normalize_settings,
    parse_linear,
    policy_kwargs_literal,
)

JAX_PPO_KEYS = ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "learning_rate",
                "clip_range", "ent_coef", "vf_coef", "max_grad_norm", "normalize_advantage",
                "policy_kwargs")
"""PPO constructor arguments of SB3 that the JAX backend implements, with SB3's meaning."""
OTHER_KEYS = ("n_timesteps", "n_envs", "policy", "normalize")
POLICY_KEYS = ("net_arch", "activation_fn", "log_std_init", "ortho_init")
"""`policy_kwargs` entries the JAX policy implements."""


@dataclasses.dataclass(frozen=True)
class PPOConfig:
    """PPO hyperparameters (SB3 names and defaults) and the derived batch layout.

    learning_rate: initial Adam step; `lr_schedule` "linear" (rl-zoo `lin_X`: decays to 0 over
    `total_timesteps`, updated once per rollout as SB3 does) or "constant".
    pi_layers / vf_layers: hidden widths of the separate policy and value MLPs.
    norm_obs / norm_reward / clip_obs / clip_reward: VecNormalize's running normalisation.
    """

    total_timesteps: int = 1_000_000
    n_envs: int = 16
    n_steps: int = 2048
    batch_size: int = 64
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    learning_rate: float = 3e-4
    lr_schedule: str = "constant"
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    normalize_advantage: bool = True
    pi_layers: tuple[int, ...] = (64, 64)
    vf_layers: tuple[int, ...] = (64, 64)
    activation: str = "Tanh"
    log_std_init: float = 0.0
    ortho_init: bool = True
    norm_obs: bool = True
    norm_reward: bool = True
    clip_obs: float = 10.0
    clip_reward: float = 10.0

    def __post_init__(self) -> None:
        if self.n_envs < 1 or self.n_steps < 1 or self.total_timesteps < 1:
            raise ValueError("n_envs, n_steps and n_timesteps must be >= 1")
        if self.batch_size < 1 or self.rollout_size % self.batch_size:
            raise ValueError(f"batch_size {self.batch_size} must divide n_envs x n_steps = "
                             f"{self.rollout_size}")
        if self.n_epochs < 1:
            raise ValueError("n_epochs must be >= 1")
        if self.lr_schedule not in ("linear", "constant"):
            raise ValueError(f"lr_schedule must be linear or constant, got {self.lr_schedule!r}")
        if self.activation not in ACTIVATION_NAMES:
            raise ValueError(f"activation {self.activation!r}; valid: {list(ACTIVATION_NAMES)}")

    @property
    def rollout_size(self) -> int:
        """Transitions per update: n_envs x n_steps."""
        return self.n_envs * self.n_steps

    @property
    def n_minibatches(self) -> int:
        return self.rollout_size // self.batch_size

    @property
    def n_updates(self) -> int:
        """Rollout-update iterations to reach `total_timesteps` (rounded up, as SB3 does)."""
        return math.ceil(self.total_timesteps / self.rollout_size)

    @classmethod
    def from_hyperparams(cls, hyperparams: dict[str, Any]) -> PPOConfig:
        """The config of a hyperparameter-file entry (resolved `n_timesteps` and `n_envs`)."""
        unknown = sorted(set(hyperparams) - set(JAX_PPO_KEYS) - set(OTHER_KEYS))
        if unknown:
            raise ValueError(f"jax backend: hyperparameter(s) {unknown} not implemented; "
                             f"valid: {sorted(JAX_PPO_KEYS + OTHER_KEYS)}")
        policy = hyperparams.get("policy", "MlpPolicy")
        if policy != "MlpPolicy":
            raise ValueError(f"jax backend: policy {policy!r} not implemented (MlpPolicy only)")
        values: dict[str, Any] = {k: hyperparams[k] for k in JAX_PPO_KEYS
                                  if k in hyperparams and k != "policy_kwargs"}
        if "n_timesteps" in hyperparams:
            values["total_timesteps"] = int(float(hyperparams["n_timesteps"]))
        if "n_envs" in hyperparams:
            values["n_envs"] = int(hyperparams["n_envs"])
        lr, linear = parse_linear("learning_rate", values.get("learning_rate", cls.learning_rate))
        if isinstance(lr, str):
            raise ValueError(f"learning_rate {lr!r}: a number or lin_X")
        values["learning_rate"] = lr
        if linear:
            values["lr_schedule"] = "linear"
        if isinstance(values.get("clip_range"), str):
            raise ValueError("jax backend: clip_range must be a number (no schedule)")
        normalize = normalize_settings(hyperparams.get("normalize", True))
        values.update(normalize if normalize is not None
                      else {"norm_obs": False, "norm_reward": False})
        values.update(_policy_values(hyperparams.get("policy_kwargs")))
        for key in ("n_steps", "batch_size", "n_epochs"):
            if key in values:
                values[key] = int(values[key])
        for key in ("gamma", "gae_lambda", "learning_rate", "clip_range", "ent_coef",
                    "vf_coef", "max_grad_norm"):
            if key in values:
                values[key] = float(values[key])
        return cls(**values)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def _policy_values(raw: Any) -> dict[str, Any]:
    raw = policy_kwargs_literal(raw)
    unknown = sorted(set(raw) - set(POLICY_KEYS))
    if unknown:
        raise ValueError(f"jax backend: policy_kwargs {unknown} not implemented; valid: "
                         f"{list(POLICY_KEYS)}")
    values: dict[str, Any] = {}
    if "net_arch" in raw:
        arch = raw["net_arch"]
        if isinstance(arch, dict):
            if set(arch) - {"pi", "vf"}:
                raise ValueError(f"net_arch keys must be pi and vf, got {sorted(arch)}")
            pi, vf = arch.get("pi", []), arch.get("vf", [])
        else:
            pi = vf = arch
        try:
            values["pi_layers"] = tuple(int(w) for w in pi)
            values["vf_layers"] = tuple(int(w) for w in vf)
        except (TypeError, ValueError) as err:
            raise ValueError(f"net_arch {arch!r}: lists of layer widths expected") from err
    if "activation_fn" in raw:
        values["activation"] = class_name("activation_fn", raw["activation_fn"])
    if "log_std_init" in raw:
        values["log_std_init"] = float(raw["log_std_init"])
    if "ortho_init" in raw:
        values["ortho_init"] = bool(raw["ortho_init"])
    return values
