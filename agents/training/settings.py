"""The settings of a training run: `TrainArgs`, one field per `train.py` flag, and how a
resumed run takes them back.

`TrainArgs` is what every trainer reads (`agents.training.experiment`); the command line
(`agents.train`) builds its parser from the fields. With `--resume` the run's stored settings
win, but for `RESUME_OVERRIDES` given anew (`resolve_args`).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

from agents.common import runs
from agents.common.tasks import ENV_IDS, training_params
from agents.sb3.algorithms import ALGORITHM_NAMES

BACKENDS = ("sb3", "jax")
JAX_ALGORITHMS = ("ppo", "apg")
"""Algorithms of the jax backend: PPO (`agents.jaxrl.ppo`) and the analytic policy gradient
through the simulator (`agents.jaxrl.apg`)."""
RESUME_OVERRIDES = ("total_timesteps", "final_eval_episodes", "baselines", "evaluate_best",
                    "animate", "progress_bar", "verbose", "torch_threads", "mesh")
"""Flags that `--resume` takes from the command line; every other setting is the run's own."""


def _field(default: Any, help: str, **kwargs: Any) -> Any:  # noqa: A002
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default),
                                 metadata={"help": help, **kwargs})
    return dataclasses.field(default=default, metadata={"help": help, **kwargs})


@dataclasses.dataclass
class TrainArgs:
    """Arguments of a training run (each field is a `train.py` flag, `_` written `-`)."""

    algo: str = _field("ppo", "algorithm: ppo, sac or td3 (sb3 backend); ppo or apg "
                       "(jax backend; apg: backpropagation through the simulator)")
    backend: str = _field("sb3", "sb3 (stable-baselines3 + torch) or jax (PPO compiled end to "
                          "end with the env, agents.jaxrl; --algo apg needs it)")
    seeds: str | None = _field(None, "jax backend: several seeds trained together in one "
                               "vmapped program, e.g. 0-7 or 0,3,5 (default: --seed)")
    residual_scale: float = _field(0.0, "jax backend: learn a correction on top of LQI with this "
                                   "authority in command units (agents.jaxrl.residual; 0: "
                                   "the policy steers alone)")
    mesh: str = _field("auto", "jax backend: device layout SEEDSxENVS, e.g. 2x1 (auto: the "
                       "devices that divide the seed count, on the seed axis)")
    env_id: str = _field("HempHarvester-v0", "env id: the key looked up in the "
                         "hyperparameter file")
    row: str = _field("random", "HempHarvester-v1: the row to train on (a built-in name such "
                      "as random, arc:60, s_curve, or a .csv/.geojson file)")
    scenario: str = _field("field", "env scenario for training and evaluation: nominal, field "
                           "or hard")
    seed: int = _field(0, "seed of torch, numpy and the training envs (env i gets seed + i)")
    total_timesteps: int | None = _field(None, "env steps to train for (default: n_timesteps "
                                         "of the hyperparameter file); with --resume the new "
                                         "total")
    n_envs: int | None = _field(None, "parallel envs in the batched VecEnv (default: n_envs of "
                                "the hyperparameter file)")
    hyperparams_file: str | None = _field(None, "YAML file of hyperparameters keyed by env id "
                                          "(default: agents/hyperparams/ALGO.yml)")
    hyperparams: list[str] = _field([], "overrides KEY=VALUE (YAML values, dotted keys for "
                                    "nested entries), e.g. learning_rate=1e-4 "
                                    "policy_kwargs.net_arch=[128,128]", nargs="*")
    reward: list[str] = _field([], "env reward overrides NAME=VALUE (fields of "
                               "hemp_env.envs.rewards.RewardParams), e.g. header_scale=0.03",
                               nargs="*")
    episode_steps: int | None = _field(None, "episode length in control steps (default 600 = "
                                       "60 s)")
    run_dir: str | None = _field(None, "run folder (default: runs/ALGO_SCENARIO_seedSEED)")
    resume: str | None = _field(None, "continue the run in this folder from its latest "
                                "checkpoint with its own settings; --total-timesteps (a new "
                                "total), the final-evaluation flags, --progress-bar, --verbose "
                                "and --torch-threads may be given anew")
    eval_freq: int = _field(50_000, "env steps between periodic evaluations (0: none)")
    eval_episodes: int = _field(16, "held-out episodes per periodic evaluation")
    checkpoint_freq: int = _field(250_000, "env steps between checkpoints (0: none)")
    final_eval_episodes: int = _field(50, "held-out episodes of the final comparison (0: skip "
                                      "it)")
    baselines: list[str] = _field(["fixed:0", "calibrated", "lqr", "lqi", "stanley",
                                   "stanley_header", "pure_pursuit", "pure_pursuit_header"],
                                  "baselines of the final comparison (specs of "
                                  "agents.evaluate)", nargs="*")
    evaluate_best: bool = _field(True, "also evaluate the best model of the periodic "
                                 "evaluation (row ALGO_best) in the final comparison")
    animate: bool = _field(True, "render GIFs of one episode of the agent and of the "
                           "calibrated fixed angle in the final report")
    progress_bar: bool = _field(True, "show SB3's progress bar")
    torch_threads: int = _field(1, "torch CPU threads")
    device: str = _field("cpu", "torch device")
    verbose: int = _field(0, "SB3 verbosity (0, 1, 2)")

    def validate(self) -> None:
        """`ValueError` naming the first invalid argument."""
        if self.backend not in BACKENDS:
            raise ValueError(f"unknown backend {self.backend!r}; valid: {list(BACKENDS)}")
        if self.backend == "sb3" and (self.seeds is not None or self.mesh != "auto"
                                      or self.residual_scale != 0):
            raise ValueError("--seeds and --mesh need --backend jax, as does --residual-scale")
        if not 0.0 <= self.residual_scale <= 2.0:
            raise ValueError(f"--residual-scale must lie in [0, 2], got {self.residual_scale}")
        valid = ALGORITHM_NAMES if self.backend == "sb3" else JAX_ALGORITHMS
        if self.algo not in valid:
            raise ValueError(f"unknown algorithm {self.algo!r} for the {self.backend} backend; "
                             f"valid: {list(valid)}")
        if self.env_id not in ENV_IDS:
            raise ValueError(f"unknown env id {self.env_id!r}; valid: {list(ENV_IDS)}")
        from hemp_env.envs.disturbances import SCENARIOS

        if self.scenario not in SCENARIOS:
            raise ValueError(f"unknown scenario {self.scenario!r}; valid: {list(SCENARIOS)}")
        for name in ("total_timesteps", "n_envs", "episode_steps"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {value}")
        for name in ("eval_freq", "checkpoint_freq", "final_eval_episodes"):
            if getattr(self, name) < 0:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 0")
        if self.eval_episodes < 1 or self.torch_threads < 1:
            raise ValueError("--eval-episodes and --torch-threads must be >= 1")


def resolve_args(args: TrainArgs) -> TrainArgs:
    """`args`, or with `--resume` the run's stored arguments, with the `RESUME_OVERRIDES`
    flags that `args` sets to other than their defaults."""
    if not args.resume:
        return args
    run_dir = Path(args.resume)
    resumed = type(args)(**runs.read_config(run_dir)["args"])
    resumed.resume = resumed.run_dir = str(run_dir)
    defaults = type(args)()
    for name in RESUME_OVERRIDES:
        if getattr(args, name) != getattr(defaults, name):
            setattr(resumed, name, getattr(args, name))
    return resumed


def reward_overrides(texts: list[str]) -> dict[str, float] | None:
    """`--reward NAME=VALUE` texts as a dict of floats (None when empty)."""
    values = {}
    for text in texts:
        name, sep, value = text.partition("=")
        try:
            values[name] = float(value)
        except ValueError:
            sep = ""
        if not sep or not name:
            raise ValueError(f"reward override {text!r} must be NAME=NUMBER")
    return values or None


def make_params(args: TrainArgs) -> Any:
    """The env params of the run's env id, scenario, row (random rows: the training pool),
    reward overrides and episode length."""
    options: dict[str, Any] = {"reward": reward_overrides(list(args.reward))}
    if args.episode_steps is not None:
        options["max_steps"] = args.episode_steps
    return training_params(args.env_id, args.scenario, args.row, **options)
