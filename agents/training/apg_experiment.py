"""The analytic-policy-gradient trainer of the experiment skeleton:
`python train.py --algo apg`.

The run folder has the JAX backend's contract (`agents.training.jax_ppo_experiment`):
config.json (with
`"algo": "apg"`, `"backend": "jax"`, the resolved `APGConfig` as `apg`, the policy settings as
`policy`, the residual), env_params.json, hyperparams.yml (from `agents/hyperparams/apg.yml`
and `--hyperparams`), `model.npz` (final), `best_model.npz` (lowest objective on the
validation episodes, seeds `agents.common.episodes.VALIDATION_SEED` + i, written only when it
beats the zero correction, i.e. LQI), progress.csv (one row per update), checkpoints/ of the
whole training state (every `--checkpoint-freq` env steps, at Ctrl-C and at the end),
`--resume`, and the final comparison in report/. The best model is the one of the lowest
objective (`agents.jaxrl.apg`: the header MSE plus `--steering-rate-weight` x the
steering-rate MS) on the validation episodes; with the weight 0, the lowest header RMS. Env
steps are counted as updates x n_envs x episode length; `--total-timesteps` sets the number of
updates through them.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.common import runs
from agents.common.episodes import VALIDATION_SEED
from agents.common.watchdog import beat, on_stall
from agents.jaxrl.apg import APGConfig, APGState, APGTrainer
from agents.jaxrl.checkpoint import checkpoint_path, latest_state, load_tree, save_tree
from agents.jaxrl.normalization import RunningMoments
from agents.jaxrl.policy import save_policy
from agents.training.experiment import Experiment, StopRequest, crossed
from agents.training.settings import field_names, make_params
from hemp_env.wrappers.vector import core_of

PROGRESS = "progress.csv"
PROGRESS_COLUMNS = ("update", "num_timesteps", "header_rms_m", "terminated_share", "grad_norm",
                    "finite", "validation_header_rms_m", "validation_terminated", "wall_time_s",
                    "steering_rate_rms_rad_s", "validation_steering_rate_rms_rad_s",
                    "validation_objective")


class APGExperiment(Experiment):
    """An APG run: a residual on LQI trained by backpropagation through the simulator."""

    backend = "jax"

    def setup(self) -> None:
        if self.args.reward:
            raise ValueError("--algo apg minimises the header error itself: --reward does not "
                             "apply")
        if not self.resuming:
            if self.args.residual_scale:
                self.hyperparams["residual_scale"] = self.args.residual_scale
            if self.args.n_envs:
                self.hyperparams["n_envs"] = self.args.n_envs
            if self.args.steering_rate_weight is not None:
                self.hyperparams["steering_rate_weight"] = self.args.steering_rate_weight
        self.horizon = int(np.asarray(core_of(self.params).per_env(self.params).max_steps))
        values = dict(self.hyperparams)
        if self.args.total_timesteps:
            n_envs = int(values.get("n_envs", APGConfig.n_envs))
            values["n_updates"] = max(1, math.ceil(self.args.total_timesteps
                                                   / (n_envs * self.horizon)))
        self.apg = APGConfig.from_dict(values)
        self.steps_per_update = self.apg.n_envs * self.horizon

    def find_checkpoint(self) -> tuple[Path, int] | None:
        return latest_state(self.run_dir / runs.CHECKPOINTS)

    @property
    def total_timesteps(self) -> int:
        return self.apg.n_updates * self.steps_per_update

    def settings(self) -> dict[str, Any]:
        return {**super().settings(), "n_envs": self.apg.n_envs, "apg": self.apg.to_dict(),
                "policy": self.apg.policy_settings(), "compile_time_s": 0.0,
                "residual": {"base": "lqi", "scale": self.apg.residual_scale,
                             "history": self.apg.history, "gru_size": self.apg.gru_size}}

    def train(self) -> str:
        """Compile, train, save; "complete" or "interrupted"."""
        import jax

        from agents.control.lqi_residual import residual_core

        started = time.perf_counter()
        kind = residual_core(self.params, self.apg.residual_scale, self.apg.history)
        obs_size = kind.bounds(self.params)[0].shape[0]
        validation = range(VALIDATION_SEED, VALIDATION_SEED + self.args.eval_episodes)
        clean = None
        if self.args.gnss_fault_share < 1.0:  # the same env and observation without faults
            clean = make_params(dataclasses.replace(self.args, gnss_faults=False))
        more = []
        for field in field_names(self.args)[1:]:  # further fields share the batch
            args = dataclasses.replace(self.args, field=field)
            params = make_params(args)
            if kind.bounds(params)[0].shape[0] != obs_size:
                raise ValueError(f"field {field} gives another observation size")
            more.append((params, None if clean is None else make_params(
                dataclasses.replace(args, gnss_faults=False)),
                int(np.asarray(core_of(params).per_env(params).max_steps))))
        trainer = APGTrainer(self.apg, kind, self.params, obs_size, self.horizon, validation,
                             clean, self.args.gnss_fault_share, more)
        key = jax.random.PRNGKey(self.args.seed)
        if self.checkpoint is None:
            self.write_settings()
            state, moments = trainer.init(key)
            # the zero correction is LQI: a best model must beat it on the validation episodes
            start = jax.device_get(trainer.validate(state.params, moments))
            best = float(start["objective"]) if int(start["terminated"]) == 0 else math.inf
            self.config["validation_header_rms_lqi_m"] = float(start["header_rms"])
            self.config["validation_steering_rate_rms_lqi_rad_s"] = float(
                start["steering_rate_rms"])
            self.config["validation_objective_lqi"] = best
            print(f"validation of the zero correction (LQI): header RMS "
                  f"{float(start['header_rms']) * 100:.3f} cm, steering rate RMS "
                  f"{math.degrees(float(start['steering_rate_rms'])):.2f} deg/s", flush=True)
        else:
            path, steps = self.checkpoint
            template = (*jax.eval_shape(trainer.init, key), np.zeros((), np.float32))
            (state, moments, best), _ = load_tree(path, template)
            state, moments = jax.device_put((state, moments))
            best = float(best)
            if "validation_objective_lqi" not in self.config:  # stored as the header RMS
                best = best ** 2
            print(f"resuming {self.run_dir} from {path.name} at {steps} steps", flush=True)
        tick = time.perf_counter()
        state, metrics = trainer.update(state, moments)  # compiles; the first update counts
        jax.block_until_ready(metrics)
        compile_s = time.perf_counter() - tick
        status, state, best = self.learn(trainer, state, moments, metrics, best, started)
        save_policy(self.run_dir / runs.JAX_MODEL, state.params, moments)
        self.config.update(compile_time_s=float(self.config.get("compile_time_s", 0.0))
                           + compile_s, best_validation_objective=best)
        return status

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
                on_stall(lambda: self.save_state(state, moments, best,
                                                 update * self.steps_per_update))
                while True:
                    beat()
                    metrics = jax.device_get(metrics)
                    steps = update * self.steps_per_update
                    row = [update, steps, float(metrics["header_rms"]),
                           float(metrics["terminated"]), float(metrics["grad_norm"]),
                           bool(metrics["finite"]), "", "",
                           time.perf_counter() - started, float(metrics["steering_rate_rms"]),
                           "", ""]
                    last = update >= c.n_updates
                    if last or crossed(steps, self.steps_per_update, args.eval_freq):
                        result = jax.device_get(trainer.validate(state.params, moments))
                        rms, terminated = float(result["header_rms"]), int(
                            result["terminated"])
                        rate, objective = (float(result["steering_rate_rms"]),
                                           float(result["objective"]))
                        row[6:8] = [rms, terminated]
                        row[10:12] = [rate, objective]
                        if terminated == 0 and objective < best:
                            best = objective
                            save_policy(self.run_dir / runs.JAX_BEST_MODEL, state.params, moments)
                        print(f"update {update}/{c.n_updates} ({steps} steps): validation "
                              f"header RMS {rms * 100:.3f} cm, steering rate RMS "
                              f"{math.degrees(rate):.2f} deg/s, objective {objective:.4g}, "
                              f"terminated {terminated}, best {best:.4g}", flush=True)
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
            self.interrupted(steps, self.save_state(state, moments, best, steps))
        finally:
            stop.release()
            on_stall(None)
        if status == "complete":
            self.save_state(state, moments, best, update * self.steps_per_update)
        return status, state, best

    def save_state(self, state: APGState, moments: RunningMoments, best: float, steps: int
                   ) -> Path:
        path = checkpoint_path(self.run_dir / runs.CHECKPOINTS, steps)
        return save_tree(path, (state, moments, np.asarray(best, np.float32)),
                         num_timesteps=steps)

    def trained_policies(self) -> dict[str, Any]:
        policies = {"apg_residual": self.load_policy(self.run_dir)}
        if self.args.evaluate_best and (self.run_dir / runs.JAX_BEST_MODEL).is_file():
            policies["apg_residual_best"] = self.load_policy(self.run_dir / runs.JAX_BEST_MODEL)
        return policies

    def report_notes(self) -> list[str]:
        c = self.config
        memory = (f"a GRU of {self.apg.gru_size} units" if self.apg.gru_size else
                  f"a frame stack of {self.apg.history}" if self.apg.history else "no memory")
        return [f"APG (backpropagation through the simulator): {self.apg.n_updates} updates "
                f"of {self.apg.n_envs} episodes ({memory}, steering-rate weight "
                f"{self.apg.steering_rate_weight:g} m^2/(rad/s)^2), training "
                f"{c['train_wall_time_s'] / 60:.1f} min (compile {c['compile_time_s']:.0f} "
                f"s); `_best`: the lowest objective on {self.args.eval_episodes} validation "
                f"episodes (seeds {VALIDATION_SEED}+)."]
