"""Train an SB3 agent on HempHarvester-v0 and compare it with the baselines.

    python train.py                       # PPO with agents/hyperparams/ppo.yml, 'field' scenario
    python train.py --algo sac --seed 1 --hyperparams learning_rate=1e-4 batch_size=512
    python train.py --resume runs/ppo_field_seed0 --total-timesteps 4000000
    python train.py --help

The command line only: `TrainArgs` (one field per flag), the parser and `main`. The run itself
is `agents.experiment.Experiment`: the JAX-batched SB3 VecEnv (`hemp_env.wrappers.sb3_vec`) in
`VecMonitor` and `VecNormalize`, a periodic `EvalCallback` on held-out seeds
(`agents.callbacks.EVAL_SEED` + i), a `CheckpointCallback`, SB3's progress bar and TensorBoard
logs, all seeded. Hyperparameters: `agents.hyperparams`. The run folder (`agents.runs`) receives
everything needed to reproduce and reload the run. Ctrl-C saves a checkpoint that
`--resume RUN_DIR` continues from. At the end the final model is evaluated against the
baselines on `final_eval_episodes` held-out episodes (`agents.evaluate`); the report goes to
RUN_DIR/report/ and the table is printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Sequence
from typing import Any

from agents import runs
from agents.experiment import Experiment
from agents.hyperparams import ALGORITHM_NAMES

__all__ = ["BACKENDS", "TrainArgs", "build_parser", "main", "parse_args", "train"]

BACKENDS = ("sb3", "jax")
JAX_ALGORITHMS = ("ppo", "apg")
"""Algorithms of the jax backend: PPO (`agents.jaxrl.ppo`) and the analytic policy gradient
through the simulator (`agents.jaxrl.apg`)."""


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
                          "end with the env, agents.jaxrl)")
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


def build_parser() -> argparse.ArgumentParser:
    """The `train.py` command line, one flag per `TrainArgs` field."""
    parser = argparse.ArgumentParser(
        prog="python train.py",
        description="Train an SB3 agent to steer the hemp harvesting aggregate straight, then "
                    "compare it with fixed-angle and classical baselines on held-out episodes.",
        epilog="Hyperparameters: agents/hyperparams/{ppo,sac,td3}.yml. Run folder contents: "
               "see agents/runs.py. Exit status 2 on bad input, 130 after Ctrl-C.")
    for f in dataclasses.fields(TrainArgs):
        flag = "--" + f.name.replace("_", "-")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        kind = f.type if isinstance(f.type, str) else str(f.type)
        text = f.metadata["help"]
        if default not in (None, []) and kind != "bool":
            shown = " ".join(default) if isinstance(default, list) else default
            text += f" (default: {shown})"
        if kind == "bool":
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=default,
                                help=text + f" (default: {'on' if default else 'off'})")
        elif "list" in kind:
            parser.add_argument(flag, nargs=f.metadata.get("nargs", "*"), default=default,
                                help=text)
        else:
            convert = int if "int" in kind else float if "float" in kind else str
            parser.add_argument(flag, type=convert, default=default, help=text)
    return parser


def parse_args(argv: Sequence[str] | None = None) -> TrainArgs:
    """`TrainArgs` from the command line `argv` (default: `sys.argv[1:]`)."""
    return TrainArgs(**vars(build_parser().parse_args(argv)))


def train(args: TrainArgs) -> dict[str, Any]:
    """Run (or resume) training and the final comparison; returns the run's config dict."""
    if args.resume:
        stored = runs.read_config(args.resume)
        args.backend, args.algo = stored.get("backend", "sb3"), stored.get("algo", args.algo)
    if args.backend == "jax" and args.algo == "apg":
        from agents.jaxrl.apg_experiment import APGExperiment

        return APGExperiment(args).run()
    if args.backend == "jax":
        from agents.jaxrl.experiment import JaxExperiment

        return JaxExperiment(args).run()
    return Experiment(args).run()


def main(argv: Sequence[str] | None = None) -> int:
    """`train.py` entry point: exit code 0 when training completed, 130 after Ctrl-C (a
    checkpoint saved), 2 with a one-line message for bad input."""
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    try:
        args = parse_args(argv)
        config = train(args)
    except (ValueError, FileNotFoundError, FileExistsError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    summary = {k: config.get(k) for k in ("status", "num_timesteps", "train_wall_time_s",
                                          "peak_memory_mb")}
    print(json.dumps(summary), flush=True)
    return 0 if config["status"] == "complete" else 130


if __name__ == "__main__":
    sys.exit(main())
