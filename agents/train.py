"""Train an SB3 agent on HempHarvester-v0 and compare it with the baselines.

    python train.py                       # PPO with agents/hyperparams/ppo.yml, 'field' scenario
    python train.py --algo sac --seed 1 --hyperparams learning_rate=1e-4 batch_size=512
    python train.py --resume runs/ppo_field_seed0 --total-timesteps 4000000
    python train.py --help

Training runs on the JAX-batched SB3 VecEnv (`hemp_env.wrappers.sb3_vec`) wrapped in `VecMonitor` and
`VecNormalize`, with a periodic `EvalCallback` on held-out seeds (`EVAL_SEED` + i), a
`CheckpointCallback`, SB3's progress bar and TensorBoard logs, all seeded. The run folder
(`agents.runs`) receives everything needed to reproduce and reload the run. Ctrl-C saves a
checkpoint that `--resume RUN_DIR` continues from. At the end the final model is evaluated
against the baselines on `final_eval_episodes` held-out episodes (`agents.evaluate`); the report
goes to RUN_DIR/report/ and the table is printed.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import copy
import dataclasses
import inspect
import json
import os
import re
import resource
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"
REPLAY_BUFFER = "replay_buffer.pkl"
"""Replay buffer of a finished SAC/TD3 run (for `--resume`)."""
EVAL_SEED = 500_000
"""First seed of the periodic evaluation episodes (training envs use seed .. seed + n_envs - 1
and the key streams that follow; the final evaluation starts at `agents.evaluate.HELD_OUT_SEED`)."""
RESUME_OVERRIDES = ("total_timesteps", "final_eval_episodes", "baselines", "evaluate_best",
                    "animate", "progress_bar", "verbose", "torch_threads")
"""Flags that `--resume` takes from the command line; every other setting is the run's own."""
SPECIAL_KEYS = ("n_timesteps", "n_envs", "policy", "normalize", "noise_type", "noise_std")
"""Hyperparameter-file keys that are not arguments of the algorithm's constructor."""


ALGORITHM_NAMES = ("ppo", "sac", "td3")


def algorithm_class(name: str) -> type:
    """The SB3 class of an algorithm name; `ValueError` listing the valid names otherwise."""
    if name not in ALGORITHM_NAMES:
        raise ValueError(f"unknown algorithm {name!r}; valid: {list(ALGORITHM_NAMES)}")
    import stable_baselines3

    return getattr(stable_baselines3, name.upper())


def limit_threads(threads: int = 1) -> None:
    """Keep torch to `threads` CPU threads: JAX's XLA runs the env on its own thread pool, and
    both competing for two cores makes training several times slower."""
    import torch

    torch.set_num_threads(threads)
    # the interop pool can be sized once per process, before any parallel work
    with contextlib.suppress(RuntimeError):
        torch.set_num_interop_threads(threads)


def _field(default: Any, help: str, **kwargs: Any) -> Any:  # noqa: A002
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default),
                                 metadata={"help": help, **kwargs})
    return dataclasses.field(default=default, metadata={"help": help, **kwargs})


@dataclasses.dataclass
class TrainArgs:
    """Arguments of a training run (each field is a `train.py` flag, `_` written `-`)."""

    algo: str = _field("ppo", "algorithm: ppo, sac or td3")
    env_id: str = _field("HempHarvester-v0", "env id: the key looked up in the "
                         "hyperparameter file")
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
        if self.algo not in ALGORITHM_NAMES:
            raise ValueError(f"unknown algorithm {self.algo!r}; valid: {list(ALGORITHM_NAMES)}")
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
            convert = int if "int" in kind else str
            parser.add_argument(flag, type=convert, default=default, help=text)
    return parser


def parse_args(argv: Sequence[str] | None = None) -> TrainArgs:
    return TrainArgs(**vars(build_parser().parse_args(argv)))


# ------------------------------------------------------------------ hyperparameters
def _parse_override(text: str) -> tuple[list[str], Any]:
    if "=" not in text:
        raise ValueError(f"hyperparameter override {text!r} must be KEY=VALUE")
    key, value = text.split("=", 1)
    if not key:
        raise ValueError(f"hyperparameter override {text!r} has no key")
    return key.split("."), yaml.safe_load(value)


def load_hyperparams(algo: str, env_id: str, path: str | None = None,
                     overrides: Sequence[str] = ()) -> dict[str, Any]:
    """The hyperparameters of `env_id` in the algorithm's file, with `overrides` applied."""
    file = Path(path) if path else HYPERPARAMS_DIR / f"{algo}.yml"
    if not file.is_file():
        raise FileNotFoundError(f"hyperparameter file {str(file)!r} not found")
    try:
        content = yaml.safe_load(file.read_text()) or {}
    except yaml.YAMLError as err:
        raise ValueError(f"{str(file)!r} is not valid YAML: {err}") from err
    if env_id not in content:
        raise ValueError(f"{str(file)!r} has no entry for env id {env_id!r} "
                         f"(entries: {sorted(content)})")
    params = copy.deepcopy(content[env_id])
    for text in overrides:
        keys, value = _parse_override(text)
        target = params
        for key in keys[:-1]:
            target = target.setdefault(key, {})
            if not isinstance(target, dict):
                raise ValueError(f"override {text!r}: {key!r} is not a mapping")
        target[keys[-1]] = value
    return params


def _schedule(value: Any) -> Any:
    """rl-zoo's 'lin_X': linear decay from X to 0 over training."""
    if isinstance(value, str) and value.startswith("lin_"):
        start = float(value[4:])
        return lambda progress: progress * start
    return value


_ACTIVATIONS = ("tanh", "relu", "elu", "leaky_relu", "gelu", "silu")


def _policy_kwargs(raw: Any) -> dict[str, Any]:
    import torch.nn as nn

    if raw is None:
        return {}
    if isinstance(raw, str):  # rl-zoo writes "dict(...)": accept literal dicts only
        text = raw.strip()
        match = re.fullmatch(r"dict\((.*)\)", text, flags=re.S)
        try:
            raw = (ast.literal_eval("{" + re.sub(r"(\w+)\s*=", r"'\1':", match.group(1)) + "}")
                   if match else ast.literal_eval(text))
        except (ValueError, SyntaxError) as err:
            raise ValueError(f"policy_kwargs {raw!r} must be a mapping of literals") from err
    if not isinstance(raw, dict):
        raise ValueError(f"policy_kwargs must be a mapping, got {raw!r}")
    kwargs = dict(raw)
    name = kwargs.get("activation_fn")
    if name is not None:
        modules = {"tanh": nn.Tanh, "relu": nn.ReLU, "elu": nn.ELU, "leaky_relu": nn.LeakyReLU,
                   "gelu": nn.GELU, "silu": nn.SiLU}
        key = str(name).lower().removeprefix("nn.")
        if key not in modules:
            raise ValueError(f"unknown activation_fn {name!r}; valid: {list(_ACTIVATIONS)}")
        kwargs["activation_fn"] = modules[key]
    return kwargs


def algorithm_kwargs(algo: str, hyperparams: dict[str, Any], n_actions: int = 1
                     ) -> dict[str, Any]:
    """Constructor keywords of the SB3 algorithm from the hyperparameters; `ValueError` for
    names the algorithm does not take."""
    cls = algorithm_class(algo)
    accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env"}
    kwargs = {k: v for k, v in hyperparams.items() if k not in SPECIAL_KEYS}
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ValueError(f"{algo}: unknown hyperparameter(s) {unknown}; valid: "
                         f"{sorted(accepted | set(SPECIAL_KEYS))}")
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        if key in kwargs:
            kwargs[key] = _schedule(kwargs[key])
    if "policy_kwargs" in kwargs:
        kwargs["policy_kwargs"] = _policy_kwargs(kwargs["policy_kwargs"])
    noise = hyperparams.get("noise_type")
    if noise is not None:
        from stable_baselines3.common.noise import NormalActionNoise

        if noise != "normal":
            raise ValueError(f"noise_type {noise!r} is not supported (use 'normal')")
        std = float(hyperparams.get("noise_std", 0.1))
        kwargs["action_noise"] = NormalActionNoise(np.zeros(n_actions), std * np.ones(n_actions))
    return kwargs


def normalize_kwargs(hyperparams: dict[str, Any], gamma: float) -> dict[str, Any] | None:
    """VecNormalize keywords from the `normalize` entry (True, False or a mapping)."""
    value = hyperparams.get("normalize", True)
    if value is False:
        return None
    kwargs = {"norm_obs": True, "norm_reward": True, "gamma": gamma}
    if isinstance(value, dict):
        unknown = sorted(set(value) - {"norm_obs", "norm_reward", "clip_obs", "clip_reward"})
        if unknown:
            raise ValueError(f"normalize: unknown key(s) {unknown}")
        kwargs.update(value)
    elif value is not True:
        raise ValueError(f"normalize must be true, false or a mapping, got {value!r}")
    return kwargs


# ------------------------------------------------------------------ environments
def make_params(args: TrainArgs) -> Any:
    from hemp_env.envs.env_params import make_env_params

    if args.episode_steps is None:
        return make_env_params(args.scenario)
    return make_env_params(args.scenario, max_steps=args.episode_steps)


def make_vec_env(params: Any, n_envs: int, seed: int, normalize: dict[str, Any] | None,
                 training: bool = True) -> Any:
    """The batched SB3 VecEnv, monitored, optionally normalised."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv

    venv: Any = VecMonitor(HempHarvesterSB3VecEnv(num_envs=n_envs, env_params=params,
                                                  max_episode_steps=None, seed=seed))
    if normalize is not None:
        venv = VecNormalize(venv, training=training, **normalize)
        if not training:
            venv.norm_reward = False
    return venv


def _held_out_eval_callback(eval_env: Any, args: TrainArgs, run_dir: Path, n_envs: int
                            ) -> Any:
    from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

    class SaveNormalizer(BaseCallback):
        def _on_step(self) -> bool:
            env = self.model.get_vec_normalize_env()
            if env is not None:
                env.save(str(run_dir / "best_vecnormalize.pkl"))
            return True

    class HeldOutEval(EvalCallback):
        """EvalCallback whose every evaluation replays the same held-out seeds."""

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.n_calls % self.eval_freq == 0:
                self.eval_env.seed(EVAL_SEED)
            return super()._on_step()

    return HeldOutEval(eval_env, n_eval_episodes=args.eval_episodes,
                       eval_freq=max(args.eval_freq // n_envs, 1),
                       log_path=str(run_dir), best_model_save_path=str(run_dir),
                       callback_on_new_best=SaveNormalizer(), deterministic=True,
                       verbose=1)


# ------------------------------------------------------------------ run folder
def default_run_dir(args: TrainArgs) -> Path:
    return Path("runs") / f"{args.algo}_{args.scenario}_seed{args.seed}"


def latest_checkpoint(run_dir: Path) -> tuple[Path, int] | None:
    """(model path, step count) of the newest checkpoint or final model of a run."""
    from agents.runs import CHECKPOINTS, MODEL, read_config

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


def _normalizer_of(model_path: Path) -> Path:
    from agents.runs import CHECKPOINTS, VECNORMALIZE

    if model_path.parent.name == CHECKPOINTS:
        steps = model_path.stem.split("_")[1]
        return model_path.parent / f"ckpt_vecnormalize_{steps}_steps.pkl"
    return model_path.parent / VECNORMALIZE


def save_checkpoint(model: Any, run_dir: Path) -> Path:
    """Save model, VecNormalize (and replay buffer) as a checkpoint named by the step count."""
    from agents.runs import CHECKPOINTS

    folder = run_dir / CHECKPOINTS
    folder.mkdir(parents=True, exist_ok=True)
    steps = model.num_timesteps
    path = folder / f"ckpt_{steps}_steps.zip"
    model.save(str(path))
    env = model.get_vec_normalize_env()
    if env is not None:
        env.save(str(folder / f"ckpt_vecnormalize_{steps}_steps.pkl"))
    if hasattr(model, "replay_buffer") and model.replay_buffer is not None:
        model.save_replay_buffer(str(folder / f"ckpt_replay_buffer_{steps}_steps.pkl"))
    return path


def _peak_memory_mb() -> float:
    """Peak resident memory of this process (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ------------------------------------------------------------------ training
def train(args: TrainArgs) -> dict[str, Any]:
    """Run (or resume) training and the final comparison; returns the run's config dict."""
    from agents import runs

    if args.resume:
        run_dir = Path(args.resume)
        stored = runs.read_config(run_dir)
        resumed = TrainArgs(**stored["args"])
        resumed.resume = str(run_dir)
        resumed.run_dir = str(run_dir)
        defaults = TrainArgs()
        for name in RESUME_OVERRIDES:  # flags given with --resume replace the stored ones
            if getattr(args, name) != getattr(defaults, name):
                setattr(resumed, name, getattr(args, name))
        args = resumed
    args.validate()
    limit_threads(args.torch_threads)

    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecNormalize

    if args.resume:  # the run's own resolved hyperparameters, whatever the files say now
        hyperparams = runs.read_config(args.resume)["hyperparams"]
    else:
        hyperparams = load_hyperparams(args.algo, args.env_id, args.hyperparams_file,
                                       args.hyperparams)
    total = int(args.total_timesteps or float(hyperparams.get("n_timesteps", 1e6)))
    n_envs = int(args.n_envs or hyperparams.get("n_envs", 16))
    params = make_params(args)
    kwargs = algorithm_kwargs(args.algo, hyperparams)
    normalize = normalize_kwargs(hyperparams, float(kwargs.get("gamma", 0.99)))
    run_dir = Path(args.run_dir) if args.run_dir else default_run_dir(args)
    if not args.resume and run_dir.exists() and any(run_dir.iterdir()):
        raise FileExistsError(f"run folder {str(run_dir)!r} exists and is not empty: pass "
                              f"--resume {run_dir} or another --run-dir")
    cls = algorithm_class(args.algo)
    set_random_seed(args.seed)
    venv = make_vec_env(params, n_envs, args.seed, normalize)

    start_steps = 0
    if args.resume:
        found = latest_checkpoint(run_dir)
        if found is None:
            raise FileNotFoundError(f"{str(run_dir)!r} has no checkpoint or model to resume")
        model_path, start_steps = found
        if normalize is not None:
            venv = VecNormalize.load(str(_normalizer_of(model_path)), venv.venv)
            venv.training = True
        model = cls.load(str(model_path), env=venv, device=args.device,
                         tensorboard_log=str(run_dir / "tb"))
        replay = (model_path.parent / f"ckpt_replay_buffer_{start_steps}_steps.pkl"
                  if model_path.parent.name == runs.CHECKPOINTS else run_dir / REPLAY_BUFFER)
        if hasattr(model, "replay_buffer") and replay.is_file():
            model.load_replay_buffer(str(replay))
        config = runs.read_config(run_dir)
        print(f"resuming {run_dir} from {model_path.name} at {model.num_timesteps} steps",
              flush=True)
    else:
        run_dir.mkdir(parents=True, exist_ok=True)
        model = cls(hyperparams.get("policy", "MlpPolicy"), venv, seed=args.seed,
                    device=args.device, verbose=args.verbose,
                    tensorboard_log=str(run_dir / "tb"), **kwargs)
        hyperparams = {**hyperparams, "n_timesteps": total, "n_envs": n_envs}
        config = {"algo": args.algo, "env_id": args.env_id, "env": runs.env_identity(params),
                  "scenario": args.scenario, "seed": args.seed, "n_envs": n_envs,
                  "total_timesteps": total, "normalize": normalize is not None,
                  "hyperparams": hyperparams, "args": dataclasses.asdict(args),
                  "versions": runs.package_versions(), "num_timesteps": 0,
                  "status": "started", "train_wall_time_s": 0.0}
        runs.write_json(run_dir / runs.ENV_PARAMS, runs.env_params_to_dict(params))
        (run_dir / runs.HYPERPARAMS).write_text(
            yaml.safe_dump({args.env_id: hyperparams}, sort_keys=False))
        runs.write_json(run_dir / runs.CONFIG, config)
    config["total_timesteps"] = total
    config["args"]["total_timesteps"] = total

    callbacks = []
    if args.checkpoint_freq > 0:
        callbacks.append(CheckpointCallback(save_freq=max(args.checkpoint_freq // n_envs, 1),
                                            save_path=str(run_dir / runs.CHECKPOINTS),
                                            name_prefix="ckpt",
                                            save_replay_buffer=args.algo != "ppo",
                                            save_vecnormalize=normalize is not None))
    if args.eval_freq > 0:
        eval_env = make_vec_env(params, args.eval_episodes, EVAL_SEED, normalize,
                                training=False)
        callbacks.append(_held_out_eval_callback(eval_env, args, run_dir, n_envs))

    remaining = max(total - model.num_timesteps, 0)
    started = time.perf_counter()
    status = "complete"
    try:
        if remaining > 0:
            model.learn(remaining, callback=CallbackList(callbacks),
                        progress_bar=args.progress_bar, reset_num_timesteps=not args.resume,
                        tb_log_name=args.algo)
    except KeyboardInterrupt:
        status = "interrupted"
        path = save_checkpoint(model, run_dir)
        print(f"\ninterrupted at {model.num_timesteps} steps: saved {path}; continue with "
              f"python train.py --resume {run_dir}", flush=True)
    elapsed = time.perf_counter() - started
    config["num_timesteps"] = int(model.num_timesteps)
    config["status"] = status
    config["train_wall_time_s"] = float(config.get("train_wall_time_s", 0.0)) + elapsed
    config["resumed_from_steps"] = start_steps if args.resume else None
    if status == "complete":
        model.save(str(run_dir / runs.MODEL))
        env = model.get_vec_normalize_env()
        if env is not None:
            env.save(str(run_dir / runs.VECNORMALIZE))
        if getattr(model, "replay_buffer", None) is not None:
            model.save_replay_buffer(str(run_dir / REPLAY_BUFFER))
    config["peak_memory_mb"] = _peak_memory_mb()
    runs.write_json(run_dir / runs.CONFIG, config)
    if status == "complete" and args.final_eval_episodes > 0:
        final_comparison(run_dir, args, params, config)
        config["peak_memory_mb"] = _peak_memory_mb()
        runs.write_json(run_dir / runs.CONFIG, config)
    return config


def final_comparison(run_dir: Path, args: TrainArgs, params: Any, config: dict[str, Any]
                     ) -> dict[str, Any]:
    """Evaluate the saved final model against the baselines; write RUN_DIR/report/."""
    from agents import runs
    from agents.evaluate import HELD_OUT_SEED, evaluate, resolve_policies

    policies: dict[str, Any] = {args.algo: runs.TrainedPolicy.load(run_dir, params)}
    if args.evaluate_best and (run_dir / runs.BEST_MODEL).is_file():
        policies[f"{args.algo}_best"] = runs.TrainedPolicy.load(run_dir / runs.BEST_MODEL,
                                                                params)
    policies.update(resolve_policies(args.baselines, params))
    started = time.perf_counter()
    chosen = None if args.animate else []
    notes = [f"Model `{args.algo}`: `{run_dir / runs.MODEL}` ({config['num_timesteps']} env "
             f"steps, seed {args.seed}, training {config['train_wall_time_s'] / 60:.1f} min); "
             f"`{args.algo}_best`: `{run_dir / runs.BEST_MODEL}`, the best of the periodic "
             f"evaluations on {args.eval_episodes} episodes of other held-out seeds.",
             f"Peak memory of the training process so far: {_peak_memory_mb():.0f} MB."]
    results = evaluate(policies, params,
                       range(HELD_OUT_SEED, HELD_OUT_SEED + args.final_eval_episodes),
                       run_dir / runs.REPORT, animate=chosen, progress=args.progress_bar,
                       notes=notes)
    config["final_eval_wall_time_s"] = time.perf_counter() - started
    config["final_eval"] = {name: {k: m[k] for k in ("header_rms_m", "tractor_rms_m",
                                                      "terminated", "mean_return")}
                            for name, m in results["metrics"].items()}
    print("\n" + results["table"], flush=True)
    print(f"\nreport: {run_dir / runs.REPORT / 'report.md'}", flush=True)
    return results


def main(argv: Sequence[str] | None = None) -> int:
    """`train.py` entry point: exit code 2 with a one-line message for bad input."""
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
