"""One analytic-policy-gradient run: `python train.py --backend jax --algo apg`.

The run folder has the JAX backend's contract (`agents.jaxrl.experiment`): config.json (with
`"algo": "apg"`, `"backend": "jax"`, the resolved `APGConfig` as `apg`, the policy settings as
`policy`, the residual), env_params.json, hyperparams.yml (from `agents/hyperparams/apg.yml`
and `--hyperparams`), `model.npz` (final), `best_model.npz` (lowest header RMS on the
validation episodes, seeds `EVAL_SEED`+, written only when it beats the zero correction, i.e.
LQI), progress.csv (one row per update), checkpoints/ of
the whole training state (every `--checkpoint-freq` env steps, at Ctrl-C and at the end),
`--resume`, and the final comparison in report/. Env steps are counted as updates x n_envs x
episode length; `--total-timesteps` sets the number of updates through them.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from agents import runs
from agents.experiment import compare_with_baselines, make_params, peak_memory_mb, resolve_args
from agents.hyperparams import load_hyperparams
from agents.jaxrl.apg import APGConfig, APGState, APGTrainer
from agents.jaxrl.checkpoint import checkpoint_path, load_tree, save_tree
from agents.jaxrl.experiment import StopRequest, crossed, default_run_dir, resume_checkpoint
from agents.jaxrl.normalization import RunningMoments
from agents.jaxrl.policy import BEST_MODEL, MODEL, save_policy
from hemp_env.wrappers.vector import core_of

if TYPE_CHECKING:
    from agents.train import TrainArgs

PROGRESS = "progress.csv"
PROGRESS_COLUMNS = ("update", "num_timesteps", "header_rms_m", "terminated_share", "grad_norm",
                    "finite", "validation_header_rms_m", "validation_terminated", "wall_time_s")


class APGExperiment:
    """An APG run from its `TrainArgs` (checked on construction, before anything is
    written)."""

    def __init__(self, args: TrainArgs) -> None:
        self.args = resolve_args(args)
        self.args.validate()
        if self.args.reward:
            raise ValueError("--algo apg minimises the header error itself: --reward does not "
                             "apply")
        if self.args.seeds is not None:
            raise ValueError("--algo apg trains one seed per run: use --seed")
        self.run_dir = (Path(self.args.run_dir) if self.args.run_dir
                        else default_run_dir(self.args, [self.args.seed]))
        self.config: dict[str, Any] = runs.read_config(self.run_dir) if self.args.resume else {}
        if self.args.resume:
            self.hyperparams = self.config["hyperparams"]
        else:
            self.hyperparams = load_hyperparams("apg", self.args.env_id,
                                                self.args.hyperparams_file,
                                                self.args.hyperparams)
            if self.args.residual_scale:
                self.hyperparams["residual_scale"] = self.args.residual_scale
            if self.args.n_envs:
                self.hyperparams["n_envs"] = self.args.n_envs
        self.params = make_params(self.args)
        self.horizon = int(np.asarray(core_of(self.params).per_env(self.params).max_steps))
        values = dict(self.hyperparams)
        if self.args.total_timesteps:
            n_envs = int(values.get("n_envs", APGConfig.n_envs))
            values["n_updates"] = max(1, math.ceil(self.args.total_timesteps
                                                   / (n_envs * self.horizon)))
        self.apg = APGConfig.from_dict(values)
        self.steps_per_update = self.apg.n_envs * self.horizon
        self.checkpoint = resume_checkpoint(self.run_dir, bool(self.args.resume))

    def write_settings(self) -> None:
        args = self.args
        self.run_dir.mkdir(parents=True, exist_ok=True)
        runs.write_json(self.run_dir / runs.ENV_PARAMS, runs.env_params_to_dict(self.params))
        (self.run_dir / runs.HYPERPARAMS).write_text(
            yaml.safe_dump({args.env_id: self.hyperparams}, sort_keys=False))
        self.config = {
            "algo": "apg", "backend": "jax", "env_id": args.env_id,
            "env": runs.env_identity(self.params), "scenario": args.scenario,
            "seed": args.seed, "seeds": [args.seed], "n_envs": self.apg.n_envs,
            "total_timesteps": self.apg.n_updates * self.steps_per_update,
            "hyperparams": self.hyperparams, "apg": self.apg.to_dict(),
            "policy": self.apg.policy_settings(), "args": dataclasses.asdict(args),
            "residual": {"base": "lqi", "scale": self.apg.residual_scale,
                         "history": self.apg.history},
            "versions": runs.package_versions(), "num_timesteps": 0, "status": "started",
            "train_wall_time_s": 0.0, "compile_time_s": 0.0}
        self.write_config()

    def write_config(self) -> None:
        self.config["peak_memory_mb"] = peak_memory_mb()
        runs.write_json(self.run_dir / runs.CONFIG, self.config)

    def run(self) -> dict[str, Any]:
        """Train, save, compare with the baselines; the config dict."""
        import jax

        from agents.callbacks import EVAL_SEED
        from agents.jaxrl.residual import residual_core

        started = time.perf_counter()
        kind = residual_core(self.params, self.apg.residual_scale, self.apg.history)
        obs_size = kind.bounds(self.params)[0].shape[0]
        validation = range(EVAL_SEED, EVAL_SEED + self.args.eval_episodes)
        trainer = APGTrainer(self.apg, kind, self.params, obs_size, self.horizon, validation)
        key = jax.random.PRNGKey(self.args.seed)
        if self.checkpoint is None:
            self.write_settings()
            state, moments = trainer.init(key)
            # the zero correction is LQI: a best model must beat it on the validation episodes
            start = jax.device_get(trainer.validate(state.params, moments))
            best = float(start["header_rms"]) if int(start["terminated"]) == 0 else math.inf
            self.config["validation_header_rms_lqi_m"] = best
            print(f"validation header RMS of the zero correction (LQI): {best * 100:.3f} cm",
                  flush=True)
        else:
            path, steps = self.checkpoint
            template = (*jax.eval_shape(trainer.init, key), np.zeros((), np.float32))
            (state, moments, best), _ = load_tree(path, template)
            state, moments = jax.device_put((state, moments))
            best = float(best)
            print(f"resuming {self.run_dir} from {path.name} at {steps} steps", flush=True)
        tick = time.perf_counter()
        state, metrics = trainer.update(state, moments)  # compiles; the first update counts
        jax.block_until_ready(metrics)
        compile_s = time.perf_counter() - tick
        status, state, best = self.learn(trainer, state, moments, metrics, best, started)
        save_policy(self.run_dir / MODEL, state.params, moments)
        self.config.update(
            status=status, compile_time_s=float(self.config.get("compile_time_s", 0.0))
            + compile_s, best_validation_header_rms_m=best,
            train_wall_time_s=float(self.config.get("train_wall_time_s", 0.0))
            + time.perf_counter() - started,
            resumed_from_steps=self.checkpoint[1] if self.checkpoint else None)
        self.write_config()
        if status == "complete" and self.args.final_eval_episodes > 0:
            self.final_comparison()
            self.write_config()
        return self.config

    def learn(self, trainer: APGTrainer, state: APGState, moments: RunningMoments,
              metrics: dict[str, Any], best: float, started: float
              ) -> tuple[str, APGState, float]:
        """Updates until `n_updates` or Ctrl-C (checkpoint saved: "interrupted")."""
        import jax

        args, c = self.args, self.apg
        progress = self.run_dir / PROGRESS
        new_file = not progress.is_file()
        status, stop = "complete", StopRequest()
        update = int(jax.device_get(state.update))
        try:
            with progress.open("a", newline="") as handle:
                writer = csv.writer(handle)
                if new_file:
                    writer.writerow(PROGRESS_COLUMNS)
                while True:
                    metrics = jax.device_get(metrics)
                    steps = update * self.steps_per_update
                    row = [update, steps, float(metrics["header_rms"]),
                           float(metrics["terminated"]), float(metrics["grad_norm"]),
                           bool(metrics["finite"]), "", "",
                           time.perf_counter() - started]
                    last = update >= c.n_updates
                    if last or crossed(steps, self.steps_per_update, args.eval_freq):
                        result = jax.device_get(trainer.validate(state.params, moments))
                        rms, terminated = float(result["header_rms"]), int(
                            result["terminated"])
                        row[6:8] = [rms, terminated]
                        if terminated == 0 and rms < best:
                            best = rms
                            save_policy(self.run_dir / BEST_MODEL, state.params, moments)
                        print(f"update {update}/{c.n_updates} ({steps} steps): validation "
                              f"header RMS {rms * 100:.3f} cm, terminated {terminated}, "
                              f"best {best * 100:.3f} cm", flush=True)
                    writer.writerow(row)
                    handle.flush()
                    self.config["num_timesteps"] = steps
                    if last:
                        break
                    if stop.requested:
                        raise KeyboardInterrupt
                    if crossed(steps, self.steps_per_update, args.checkpoint_freq):
                        self.save_state(state, moments, best, steps)
                    state, metrics = trainer.update(state, moments)
                    update += 1
        except KeyboardInterrupt:
            status = "interrupted"
            steps = update * self.steps_per_update
            path = self.save_state(state, moments, best, steps)
            print(f"\ninterrupted at {steps} steps: saved {path}; continue with "
                  f"python train.py --resume {self.run_dir}", flush=True)
        finally:
            stop.release()
        if status == "complete":
            self.save_state(state, moments, best, update * self.steps_per_update)
        return status, state, best

    def save_state(self, state: APGState, moments: RunningMoments, best: float, steps: int
                   ) -> Path:
        path = checkpoint_path(self.run_dir / runs.CHECKPOINTS, steps)
        return save_tree(path, (state, moments, np.asarray(best, np.float32)),
                         num_timesteps=steps)

    def final_comparison(self) -> dict[str, Any]:
        from agents.runs import load_trained_policy

        policies = {"apg_residual": load_trained_policy(self.run_dir, self.params)}
        if self.args.evaluate_best and (self.run_dir / BEST_MODEL).is_file():
            policies["apg_residual_best"] = load_trained_policy(self.run_dir / BEST_MODEL,
                                                                self.params)
        c = self.config
        notes = [f"APG (backpropagation through the simulator): {self.apg.n_updates} updates "
                 f"of {self.apg.n_envs} episodes, training {c['train_wall_time_s'] / 60:.1f} "
                 f"min (compile {c['compile_time_s']:.0f} s); `_best`: the lowest header RMS "
                 f"on {self.args.eval_episodes} validation episodes (seeds 500000+)."]
        return compare_with_baselines(policies, self.args, self.params, self.run_dir,
                                      self.config, notes)
