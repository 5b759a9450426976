"""One training run, in the manner of rl-baselines3-zoo's ExperimentManager.

`Experiment(args).run()` resolves the settings (the run's own with `--resume`), writes the run
folder (`agents.runs`), builds the JAX-batched SB3 VecEnvs (`hemp_env.wrappers.sb3_vec`) in
`VecMonitor` and `VecNormalize`, creates or reloads the model, trains it with checkpoints and
the held-out evaluation (`agents.callbacks`), saves it (`agents.checkpoints`) and compares it
with the baselines (`agents.evaluate`). stable_baselines3 and torch are imported where first
needed, so that argument errors and `--help` stay fast.
"""

from __future__ import annotations

import contextlib
import dataclasses
import resource
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from agents import runs
from agents.checkpoints import (
    latest_checkpoint,
    normalizer_path,
    replay_buffer_path,
    save_checkpoint,
    save_final,
)
from agents.hyperparams import (
    algorithm_class,
    algorithm_kwargs,
    load_hyperparams,
    normalize_kwargs,
)
from hemp_env.envs.env_params import EnvParams, make_env_params

if TYPE_CHECKING:
    from agents.train import TrainArgs

RESUME_OVERRIDES = ("total_timesteps", "final_eval_episodes", "baselines", "evaluate_best",
                    "animate", "progress_bar", "verbose", "torch_threads", "mesh")
"""Flags that `--resume` takes from the command line; every other setting is the run's own."""
FINAL_EVAL_METRICS = ("header_rms_m", "tractor_rms_m", "terminated", "mean_return")
"""Metrics of the final comparison copied into config.json."""


def limit_threads(threads: int = 1) -> None:
    """Keep torch to `threads` CPU threads: JAX's XLA runs the env on its own thread pool, and
    both competing for two cores makes training several times slower."""
    import torch

    torch.set_num_threads(threads)
    # the interop pool can be sized once per process, before any parallel work
    with contextlib.suppress(RuntimeError):
        torch.set_num_interop_threads(threads)


def peak_memory_mb() -> float:
    """Peak resident memory of this process (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def default_run_dir(args: TrainArgs) -> Path:
    """`runs/ALGO_SCENARIO_seedSEED`."""
    return Path("runs") / f"{args.algo}_{args.scenario}_seed{args.seed}"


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
    """The env params of the run's scenario, reward overrides and episode length; on
    HempHarvester-v1 the `RowEnvParams` of `args.row` (random rows: the training pool 0)."""
    options: dict[str, Any] = {"reward": reward_overrides(list(args.reward))}
    if args.episode_steps is not None:
        options["max_steps"] = args.episode_steps
    params = make_env_params(args.scenario, **options)
    if args.env_id == "HempHarvester-v1":
        from hemp_env.envs.row_params import make_row_env_params

        return make_row_env_params(args.row, env_params=params)
    return params


def held_out_params(params: Any) -> Any:
    """The params of final evaluations: random rows from the held-out pool on v1."""
    from hemp_env.envs.row_params import RowEnvParams, make_row_env_params

    if isinstance(params, RowEnvParams) and params.source and params.source[0] == "random":
        from agents.evaluate import HELD_OUT_ROW_SEED

        return make_row_env_params("random", env_params=params.env, row_seed=HELD_OUT_ROW_SEED,
                                   pool_size=params.source[2], preview=params.preview)
    return params


def make_vec_env(params: EnvParams, n_envs: int, seed: int, normalize: dict[str, Any] | None,
                 training: bool = True) -> Any:
    """The batched SB3 VecEnv of `n_envs` envs (env i seeded `seed` + i), monitored, and
    normalised with the VecNormalize keywords `normalize` unless None (statistics frozen and
    rewards raw when not `training`)."""
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from hemp_env.wrappers.sb3_vec import HempHarvesterSB3VecEnv

    venv: Any = VecMonitor(HempHarvesterSB3VecEnv(num_envs=n_envs, env_params=params,
                                                  max_episode_steps=None, seed=seed))
    if normalize is not None:
        venv = VecNormalize(venv, training=training, **normalize)
        if not training:
            venv.norm_reward = False
    return venv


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


class Experiment:
    """One training run (new or resumed) from its `TrainArgs`.

    The constructor resolves and checks everything that can be wrong with the input (a
    `ValueError`, `FileNotFoundError` or `FileExistsError`) before anything is written; `run()`
    trains, saves and evaluates, and returns the run's config dict (its `config.json`).
    """

    def __init__(self, args: TrainArgs) -> None:
        self.args = resolve_args(args)
        self.args.validate()
        self.run_dir = (Path(self.args.run_dir) if self.args.run_dir
                        else default_run_dir(self.args))
        self.config: dict[str, Any] = runs.read_config(self.run_dir) if self.args.resume else {}
        self.hyperparams = self._hyperparams()
        self.total_timesteps = int(self.args.total_timesteps
                                   or float(self.hyperparams.get("n_timesteps", 1e6)))
        self.n_envs = int(self.args.n_envs or self.hyperparams.get("n_envs", 16))
        self.params = make_params(self.args)
        self.algo_kwargs = algorithm_kwargs(self.args.algo, self.hyperparams)
        self.normalize = normalize_kwargs(self.hyperparams,
                                          float(self.algo_kwargs.get("gamma", 0.99)))
        self.checkpoint = self._checkpoint()
        self.resumed_from = self.checkpoint[1] if self.checkpoint else None

    def _checkpoint(self) -> tuple[Path, int] | None:
        """(model path, step count) to resume from; None for a new run, whose folder must be
        empty."""
        if self.args.resume:
            found = latest_checkpoint(self.run_dir)
            if found is None:
                raise FileNotFoundError(f"{str(self.run_dir)!r} has no checkpoint or model to "
                                        f"resume")
            return found
        if self.run_dir.exists() and any(self.run_dir.iterdir()):
            raise FileExistsError(f"run folder {str(self.run_dir)!r} exists and is not empty: "
                                  f"pass --resume {self.run_dir} or another --run-dir")
        return None

    def _hyperparams(self) -> dict[str, Any]:
        """The run's own resolved hyperparameters on resume (whatever the files say now), else
        the file's with the overrides."""
        if self.args.resume:
            return self.config["hyperparams"]
        return load_hyperparams(self.args.algo, self.args.env_id, self.args.hyperparams_file,
                                self.args.hyperparams)

    def run(self) -> dict[str, Any]:
        """Train to `total_timesteps`, save, compare with the baselines; the config dict."""
        from stable_baselines3.common.utils import set_random_seed

        limit_threads(self.args.torch_threads)
        set_random_seed(self.args.seed)
        venv = self.train_env()
        model = self.load_model(venv) if self.args.resume else self.create_model(venv)
        self.config["total_timesteps"] = self.total_timesteps
        self.config["args"]["total_timesteps"] = self.total_timesteps
        status = self.learn(model)
        if status == "complete":
            save_final(model, self.run_dir)
        self.write_config()
        if status == "complete" and self.args.final_eval_episodes > 0:
            self.final_comparison()
            self.write_config()
        return self.config

    # -------------------------------------------------------------- envs and model
    def train_env(self) -> Any:
        """The training VecEnv: `n_envs` envs seeded `seed` + i."""
        return make_vec_env(self.params, self.n_envs, self.args.seed, self.normalize)

    def eval_env(self) -> Any:
        """The periodic-evaluation VecEnv: one env per episode, seeded `EVAL_SEED` + i."""
        from agents.callbacks import EVAL_SEED

        return make_vec_env(self.params, self.args.eval_episodes, EVAL_SEED, self.normalize,
                            training=False)

    def create_model(self, venv: Any) -> Any:
        """A new model on `venv`; writes the run folder's settings files."""
        self.run_dir.mkdir(parents=True, exist_ok=True)
        model = algorithm_class(self.args.algo)(
            self.hyperparams.get("policy", "MlpPolicy"), venv, seed=self.args.seed,
            device=self.args.device, verbose=self.args.verbose,
            tensorboard_log=str(self.run_dir / "tb"), **self.algo_kwargs)
        self.write_settings()
        return model

    def load_model(self, venv: Any) -> Any:
        """The run's newest checkpoint or final model on `venv`, with its VecNormalize
        statistics and replay buffer."""
        from stable_baselines3.common.vec_env import VecNormalize

        model_path, _ = self.checkpoint
        if self.normalize is not None:
            venv = VecNormalize.load(str(normalizer_path(model_path)), venv.venv)
            venv.training = True
        model = algorithm_class(self.args.algo).load(
            str(model_path), env=venv, device=self.args.device,
            tensorboard_log=str(self.run_dir / "tb"))
        replay = replay_buffer_path(model_path)
        if hasattr(model, "replay_buffer") and replay.is_file():
            model.load_replay_buffer(str(replay))
        print(f"resuming {self.run_dir} from {model_path.name} at {model.num_timesteps} steps",
              flush=True)
        return model

    # -------------------------------------------------------------- run folder
    def write_settings(self) -> None:
        """config.json (with package versions), env_params.json and hyperparams.yml of a new
        run; the stored hyperparameters include the resolved n_timesteps and n_envs."""
        hyperparams = {**self.hyperparams, "n_timesteps": self.total_timesteps,
                       "n_envs": self.n_envs}
        args = self.args
        self.config = {"algo": args.algo, "env_id": args.env_id,
                       "env": runs.env_identity(self.params), "scenario": args.scenario,
                       "seed": args.seed, "n_envs": self.n_envs,
                       "total_timesteps": self.total_timesteps,
                       "normalize": self.normalize is not None, "hyperparams": hyperparams,
                       "args": dataclasses.asdict(args), "versions": runs.package_versions(),
                       "num_timesteps": 0, "status": "started", "train_wall_time_s": 0.0}
        runs.write_json(self.run_dir / runs.ENV_PARAMS, runs.env_params_to_dict(self.params))
        (self.run_dir / runs.HYPERPARAMS).write_text(
            yaml.safe_dump({args.env_id: hyperparams}, sort_keys=False))
        runs.write_json(self.run_dir / runs.CONFIG, self.config)

    def write_config(self) -> None:
        """config.json with the peak memory so far."""
        self.config["peak_memory_mb"] = peak_memory_mb()
        runs.write_json(self.run_dir / runs.CONFIG, self.config)

    # -------------------------------------------------------------- training
    def callbacks(self) -> Any:
        """Checkpoints every `checkpoint_freq` and held-out evaluations every `eval_freq` env
        steps (0: none)."""
        from stable_baselines3.common.callbacks import CallbackList

        from agents.callbacks import checkpoint_callback, held_out_eval_callback

        args, callbacks = self.args, []
        if args.checkpoint_freq > 0:
            callbacks.append(checkpoint_callback(self.run_dir, args.checkpoint_freq, self.n_envs,
                                                 replay_buffer=args.algo != "ppo",
                                                 vecnormalize=self.normalize is not None))
        if args.eval_freq > 0:
            callbacks.append(held_out_eval_callback(self.eval_env(), self.run_dir,
                                                    args.eval_freq, self.n_envs,
                                                    args.eval_episodes))
        return CallbackList(callbacks)

    def learn(self, model: Any) -> str:
        """Train to `total_timesteps` ("complete") or until Ctrl-C, which saves a checkpoint
        ("interrupted"); records status, step count and wall time in the config."""
        callbacks = self.callbacks()
        remaining = max(self.total_timesteps - model.num_timesteps, 0)
        started = time.perf_counter()
        status = "complete"
        try:
            if remaining > 0:
                model.learn(remaining, callback=callbacks, progress_bar=self.args.progress_bar,
                            reset_num_timesteps=not self.args.resume, tb_log_name=self.args.algo)
        except KeyboardInterrupt:
            status = "interrupted"
            path = save_checkpoint(model, self.run_dir)
            print(f"\ninterrupted at {model.num_timesteps} steps: saved {path}; continue with "
                  f"python train.py --resume {self.run_dir}", flush=True)
        elapsed = time.perf_counter() - started
        self.config.update(num_timesteps=int(model.num_timesteps), status=status,
                           train_wall_time_s=float(self.config.get("train_wall_time_s", 0.0))
                           + elapsed,
                           resumed_from_steps=self.resumed_from)
        return status

    # -------------------------------------------------------------- final comparison
    def final_comparison(self) -> dict[str, Any]:
        """Evaluate the saved final model (and the best one) against the baselines on
        `final_eval_episodes` held-out episodes; writes RUN_DIR/report/, prints the table and
        returns `agents.evaluate.evaluate`'s results."""
        args, run_dir = self.args, self.run_dir
        policies: dict[str, Any] = {args.algo: runs.TrainedPolicy.load(run_dir, self.params)}
        if args.evaluate_best and (run_dir / runs.BEST_MODEL).is_file():
            policies[f"{args.algo}_best"] = runs.TrainedPolicy.load(run_dir / runs.BEST_MODEL,
                                                                    self.params)
        return compare_with_baselines(policies, args, self.params, run_dir, self.config,
                                      self._report_notes())

    def _report_notes(self) -> list[str]:
        args, run_dir = self.args, self.run_dir
        return [f"Model `{args.algo}`: `{run_dir / runs.MODEL}` ({self.config['num_timesteps']} "
                f"env steps, seed {args.seed}, training "
                f"{self.config['train_wall_time_s'] / 60:.1f} min); `{args.algo}_best`: "
                f"`{run_dir / runs.BEST_MODEL}`, the best of the periodic evaluations on "
                f"{args.eval_episodes} episodes of other held-out seeds.",
                f"Peak memory of the training process so far: {peak_memory_mb():.0f} MB."]


def compare_with_baselines(policies: dict[str, Any], args: TrainArgs, params: EnvParams,
                           run_dir: Path, config: dict[str, Any], notes: list[str]
                           ) -> dict[str, Any]:
    """The final comparison of either backend: the trained `policies` and `args.baselines`
    on `final_eval_episodes` held-out episodes; writes RUN_DIR/report/, records the metrics
    in `config`, prints the table and returns `agents.evaluate.evaluate`'s results."""
    from agents.evaluate import HELD_OUT_SEED, evaluate, resolve_policies

    params = held_out_params(params)
    policies = {**policies, **resolve_policies(args.baselines, params)}
    started = time.perf_counter()
    results = evaluate(policies, params,
                       range(HELD_OUT_SEED, HELD_OUT_SEED + args.final_eval_episodes),
                       run_dir / runs.REPORT, animate=None if args.animate else [],
                       progress=args.progress_bar, notes=notes)
    config["final_eval_wall_time_s"] = time.perf_counter() - started
    config["final_eval"] = {name: {k: m[k] for k in FINAL_EVAL_METRICS}
                            for name, m in results["metrics"].items()}
    print("\n" + results["table"], flush=True)
    print(f"\nreport: {run_dir / runs.REPORT / 'report.md'}", flush=True)
    return results
