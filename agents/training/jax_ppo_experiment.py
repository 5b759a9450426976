"""The JAX PPO trainer of the experiment skeleton (`python train.py --backend jax`), possibly of
several seeds.

`JaxPPOExperiment` has the run-folder contract of `agents.common.runs`: config.json (with
`"backend": "jax"`, the resolved `PPOConfig` as `jax_ppo`, the mesh and the compile time),
env_params.json, hyperparams.yml, the final policy `model.npz` and the best periodic-evaluation
policy `best_model.npz` (`agents.jaxrl.policy`), evaluations.npz, TensorBoard scalars in tb/,
checkpoints/ of the whole training state (`agents.jaxrl.checkpoint`, every `--checkpoint-freq`
env steps, at Ctrl-C and at the end), `--resume`, and the final comparison in report/.

With `--seeds 0-7` the seeds train together in one compiled program (`agents.jaxrl.parallel`);
the run folder then holds the shared config.json, checkpoints/ and report/, and one folder per
seed, `seedK/`, each a run folder of its own (config.json, model.npz, best_model.npz,
evaluations.npz, tb/) that the evaluation loads like a single-seed run.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.common import runs
from agents.common.episodes import VALIDATION_SEED
from agents.common.watchdog import beat, on_stall
from agents.jaxrl.checkpoint import checkpoint_path, latest_state, load_tree, save_tree
from agents.jaxrl.config import PPOConfig
from agents.jaxrl.policy import save_policy
from agents.training.experiment import Experiment, StopRequest, crossed, peak_memory_mb

TB_TAGS = {"episode_return": "rollout/ep_rew_mean", "episode_length": "rollout/ep_len_mean",
           "episode_header_rms": "rollout/header_rms_m", "policy_loss": "train/policy_loss",
           "value_loss": "train/value_loss", "entropy_loss": "train/entropy_loss",
           "approx_kl": "train/approx_kl", "clip_fraction": "train/clip_fraction",
           "explained_variance": "train/explained_variance",
           "learning_rate": "train/learning_rate", "std": "train/std"}
"""TensorBoard tags of the per-update metrics (SB3's names where SB3 logs the same)."""


def parse_seeds(text: str) -> list[int]:
    """Seeds from `0-7`, `0,3,5` or `4`; `ValueError` for anything else or repeats."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            if "-" in part.strip()[1:]:
                first, last = (int(x) for x in part.strip().split("-"))
                if last < first:
                    raise ValueError
                seeds.extend(range(first, last + 1))
            else:
                seeds.append(int(part))
    except ValueError as err:
        raise ValueError(f"--seeds {text!r}: a range like 0-7 or a list like 0,3,5 of "
                         f"non-negative integers") from err
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds {text!r}: non-negative seeds, each once")
    return seeds


class JaxPPOExperiment(Experiment):
    """A JAX PPO run of one or more seeds (`--seeds`), optionally a residual on LQI."""

    backend = "jax"

    def seed_list(self) -> list[int]:
        return parse_seeds(self.args.seeds) if self.args.seeds else [self.args.seed]

    def setup(self) -> None:
        n_envs = int(self.args.n_envs or self.hyperparams.get("n_envs", 16))
        self.hyperparams = {**self.hyperparams, "n_timesteps": self.total_timesteps,
                            "n_envs": n_envs}
        self.ppo = PPOConfig.from_hyperparams(self.hyperparams)
        self.kind = None
        if self.args.residual_scale:
            from agents.control.lqi_residual import residual_core

            self.kind = residual_core(self.params, self.args.residual_scale)
        from agents.jaxrl.parallel import parse_mesh

        self.mesh = parse_mesh(self.args.mesh, len(self.seeds), n_envs)

    def find_checkpoint(self) -> tuple[Path, int] | None:
        return latest_state(self.run_dir / runs.CHECKPOINTS)

    @property
    def seed_dirs(self) -> list[Path]:
        """The run folder of each seed (the run folder itself for one seed)."""
        if len(self.seeds) == 1:
            return [self.run_dir]
        return [self.run_dir / f"seed{s}" for s in self.seeds]

    # -------------------------------------------------------------- run folder
    def settings(self, seed: int | None = None) -> dict[str, Any]:
        """config.json of the run (of one seed's folder with `seed`)."""
        return {**super().settings(), "seed": self.seeds[0] if seed is None else seed,
                "n_envs": self.ppo.n_envs, "total_timesteps": self.ppo.total_timesteps,
                "normalize": self.ppo.norm_obs, "jax_ppo": self.ppo.to_dict(),
                "mesh": dict(self.mesh.shape), "compile_time_s": 0.0,
                "residual": ({"base": "lqi", "scale": self.args.residual_scale}
                             if self.args.residual_scale else None)}

    def write_settings(self, folders: list[Path] | None = None) -> None:
        super().write_settings(self.seed_dirs)
        for seed, folder in zip(self.seeds, self.seed_dirs, strict=True):
            if folder != self.run_dir:
                runs.write_json(folder / runs.CONFIG, self.settings(seed))

    def write_config(self) -> None:
        """config.json of the run and of each seed's folder, with the progress so far."""
        super().write_config()
        if len(self.seeds) > 1:
            shared = ("num_timesteps", "status", "train_wall_time_s", "compile_time_s",
                      "total_timesteps", "peak_memory_mb", "resumed_from_steps")
            for seed, folder in zip(self.seeds, self.seed_dirs, strict=True):
                config = runs.read_config(folder) if (folder / runs.CONFIG).is_file() else \
                    self.settings(seed)
                config.update({k: self.config[k] for k in shared if k in self.config})
                config["args"]["total_timesteps"] = self.config["total_timesteps"]
                runs.write_json(folder / runs.CONFIG, config)

    # -------------------------------------------------------------- training
    def train(self) -> str:
        """Compile, train to `total_timesteps` or Ctrl-C, save every seed's policy."""
        from agents.jaxrl.evaluation import HeldOutEvaluator
        from agents.jaxrl.parallel import CompiledPPO, seed_keys

        program = CompiledPPO(self.ppo, self.params, self.mesh, len(self.seeds), self.kind)
        if self.checkpoint is None:
            self.write_settings()
            state = program.init(seed_keys(self.seeds))
        else:
            path, steps = self.checkpoint
            host_state, _ = load_tree(path, program.state_shapes)
            state = program.place(host_state)
            print(f"resuming {self.run_dir} from {path.name} at {steps} steps", flush=True)
        compile_s = program.compile(state)
        self.config["total_timesteps"] = self.ppo.total_timesteps
        self.config["args"]["total_timesteps"] = self.ppo.total_timesteps
        evaluator = (HeldOutEvaluator(self.ppo, self.params, self.args.eval_episodes,
                                      VALIDATION_SEED, self.kind)
                     if self.args.eval_freq > 0 else None)
        logs = TrainingLogs(self.seed_dirs, self.args.eval_episodes, resume=self.resuming)
        status, state = self.learn(program, state, evaluator, logs)
        logs.close()
        self.save_policies(state, runs.JAX_MODEL)
        self.config["compile_time_s"] = float(self.config.get("compile_time_s", 0.0)) + compile_s
        return status

    def learn(self, program: Any, state: Any, evaluator: Any, logs: TrainingLogs
              ) -> tuple[str, Any]:
        """Updates until `total_timesteps` or Ctrl-C (checkpoint saved: "interrupted")."""
        import jax

        c, args = self.ppo, self.args
        update = int(np.asarray(jax.device_get(state.update))[0])
        steps = update * c.rollout_size
        bar = progress_bar(args.progress_bar, c.total_timesteps, steps, len(self.seeds))
        status = "complete"
        stop = StopRequest()
        try:
            on_stall(lambda: self.save_state(state, steps))
            while update < c.n_updates:
                beat()
                if stop.requested:
                    raise KeyboardInterrupt
                tick = time.perf_counter()
                state, metrics = program.update(state)
                metrics = jax.device_get(metrics)
                update, steps = update + 1, (update + 1) * c.rollout_size
                fps = c.rollout_size * len(self.seeds) / (time.perf_counter() - tick)
                logs.update(steps, metrics, fps)
                if evaluator is not None and crossed(steps, c.rollout_size, args.eval_freq):
                    self.periodic_eval(state, evaluator, logs, steps)
                if crossed(steps, c.rollout_size, args.checkpoint_freq):
                    self.save_state(state, steps)
                self.config["num_timesteps"] = steps
                if bar is not None:
                    bar.update(c.rollout_size * len(self.seeds))
                    bar.set_postfix(header_rms=f"{np.nanmean(metrics['episode_header_rms']):.3f}",
                                    ret=f"{np.nanmean(metrics['episode_return']):.0f}")
        except KeyboardInterrupt:
            status = "interrupted"
            try:
                path: Path | None = self.save_state(state, steps)
            except RuntimeError:  # stopped inside an update: its donated input is gone
                found = latest_state(self.run_dir / runs.CHECKPOINTS)
                path, steps = found if found else (None, 0)
            self.interrupted(steps, path)
        finally:
            stop.release()
            on_stall(None)
            if bar is not None:
                bar.close()
        if status == "complete":
            self.save_state(state, steps)
        self.config["num_timesteps"] = steps
        return status, state

    def save_state(self, state: Any, steps: int) -> Path:
        path = checkpoint_path(self.run_dir / runs.CHECKPOINTS, steps)
        return save_tree(path, state, num_timesteps=steps)

    def save_policies(self, state: Any, name: str, which: list[int] | None = None) -> None:
        """Write each seed's policy (or those of the seed indices `which`) as `name`."""
        import jax

        for i in which if which is not None else range(len(self.seeds)):
            params, moments = jax.tree_util.tree_map(lambda x, i=i: x[i],
                                                     (state.params, state.obs_moments))
            save_policy(self.seed_dirs[i] / name, params, moments)

    def periodic_eval(self, state: Any, evaluator: Any, logs: TrainingLogs, steps: int) -> None:
        """Evaluate every seed on the held-out episodes; a new best is saved as best_model."""
        result = evaluator(state.params, state.obs_moments)
        improved = logs.evaluation(steps, result)
        if improved:
            self.save_policies(state, runs.JAX_BEST_MODEL, improved)

    # -------------------------------------------------------------- final comparison
    def trained_policies(self) -> dict[str, Any]:
        """Every seed's final model (and best)."""
        policies: dict[str, Any] = {}
        for seed, folder in zip(self.seeds, self.seed_dirs, strict=True):
            name = "ppo_jax" if len(self.seeds) == 1 else f"ppo_jax_seed{seed}"
            if self.args.residual_scale:
                name = name.replace("ppo_jax", "ppo_jax_residual")
            policies[name] = self.load_policy(folder)
            if self.args.evaluate_best and (folder / runs.JAX_BEST_MODEL).is_file():
                policies[f"{name}_best"] = self.load_policy(folder / runs.JAX_BEST_MODEL)
        return policies

    def report_notes(self) -> list[str]:
        c = self.config
        return [f"JAX PPO: {len(self.seeds)} seed(s) {self.seeds}, {c['num_timesteps']} env "
                f"steps each, training {c['train_wall_time_s'] / 60:.1f} min (compile "
                f"{c['compile_time_s']:.0f} s); `_best`: the best of the periodic evaluations "
                f"on {self.args.eval_episodes} episodes of other held-out seeds.",
                f"Peak memory of the training process so far: {peak_memory_mb():.0f} MB."]


def progress_bar(enabled: bool, total: int, done: int, n_seeds: int) -> Any:
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total * n_seeds, initial=done * n_seeds, unit="step", unit_scale=True,
                desc=f"jax ppo x{n_seeds}" if n_seeds > 1 else "jax ppo", dynamic_ncols=True)


class TrainingLogs:
    """TensorBoard scalars and the periodic-evaluation log of each seed's run folder."""

    def __init__(self, folders: list[Path], n_episodes: int, resume: bool) -> None:
        from tensorboard.summary import Writer

        self.folders = folders
        self.writers = [Writer(str(folder / "tb" / "PPO_jax")) for folder in folders]
        self.evaluations = [_read_evaluations(f) if resume else _empty_evaluations()
                            for f in folders]
        self.n_episodes = n_episodes

    def update(self, steps: int, metrics: dict[str, np.ndarray], fps: float) -> None:
        for i, writer in enumerate(self.writers):
            for key, tag in TB_TAGS.items():
                value = float(metrics[key][i])
                if np.isfinite(value):
                    writer.add_scalar(tag, value, steps)
            writer.add_scalar("time/fps", fps, steps)

    def evaluation(self, steps: int, result: dict[str, np.ndarray]) -> list[int]:
        """Log one evaluation of every seed; the seed indices whose mean return improved."""
        improved = []
        for i, writer in enumerate(self.writers):
            log = self.evaluations[i]
            mean_return = float(np.mean(result["return"][i]))
            if not log["results"] or mean_return > max(np.mean(r) for r in log["results"]):
                improved.append(i)
            log["timesteps"].append(steps)
            for key, name in (("results", "return"), ("header_rms", "header_rms"),
                              ("ep_lengths", "length"), ("terminated", "terminated")):
                log[key].append(np.asarray(result[name][i], dtype=np.float64))
            writer.add_scalar("eval/mean_reward", mean_return, steps)
            writer.add_scalar("eval/header_rms_m", float(np.mean(result["header_rms"][i])),
                              steps)
            writer.flush()
            np.savez(self.folders[i] / "evaluations.npz",
                     **{k: np.asarray(v) for k, v in log.items()})
        return improved

    def close(self) -> None:
        for writer in self.writers:
            writer.close()


def _empty_evaluations() -> dict[str, list]:
    return {"timesteps": [], "results": [], "header_rms": [], "ep_lengths": [],
            "terminated": []}


def _read_evaluations(folder: Path) -> dict[str, list]:
    path = folder / "evaluations.npz"
    if not path.is_file():
        return _empty_evaluations()
    with np.load(path) as data:
        return {k: list(data[k]) for k in _empty_evaluations() if k in data.files}
