"""The one experiment skeleton that every trainer plugs into, as rl-baselines3-zoo's
ExperimentManager separates orchestration from the learner.

`Experiment(args).run()`:

1. the constructor resolves the settings (`agents.training.settings.resolve_args`: the run's own
   with `--resume`), validates them, names the run folder (`agents.common.runs.default_run_dir`),
   reads the hyperparameters (the run's own on resume, else those of `ALGO.yml` with the
   overrides), builds
   the env params and lets the trainer set itself up (`setup`); a new run's folder must be absent
   or empty, a resumed one must have a checkpoint (`find_checkpoint`). Nothing is written before
   all of that has passed;
2. `run` calls the trainer's `train` (which writes the settings of a new run with
   `write_settings`, trains with checkpoints and Ctrl-C handling, and saves the final model),
   records status, wall time and peak memory in config.json, and on completion plays the
   trained policies (`trained_policies`) against `--baselines` on held-out episodes
   (`final_comparison`), with the report in RUN_DIR/report/.

Trainers: `agents.training.sb3_experiment` (stable-baselines3),
`agents.training.jax_ppo_experiment` (JAX PPO, several seeds in one program) and
`agents.training.apg_experiment` (analytic policy gradient).
"""

from __future__ import annotations

import dataclasses
import re
import resource
import signal
import threading
import time
from pathlib import Path
from typing import Any

import yaml

from agents.common import runs
from agents.common.episodes import HELD_OUT_SEED
from agents.common.hyperparams import load_hyperparams
from agents.common.tasks import DEFAULT_FIELD, FIELD_ENV_ID, held_out
from agents.training.settings import TrainArgs, make_params, resolve_args

FINAL_EVAL_METRICS = ("header_rms_m", "tractor_rms_m", "terminated", "mean_return")
"""Metrics of the final comparison copied into config.json."""


def peak_memory_mb() -> float:
    """Peak resident memory of this process (MB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def run_task_tag(args: TrainArgs) -> str:
    """The task part of a default run folder's name: the scenario, `_gnss` through GNSS faults
    and, on the field task, the field (`rectangle`, `random7`, a boundary file's stem) and
    `_edge` under edge guidance."""
    tag = args.scenario + ("_gnss" if args.gnss_faults else "")
    if args.env_id == FIELD_ENV_ID:
        field = args.field or DEFAULT_FIELD
        tag += "_" + re.sub(r"[^A-Za-z0-9_]", "", Path(field).stem if "." in field else field)
        tag += "_edge" if args.guidance == "edge" else ""
    return tag


def crossed(steps: int, step_size: int, every: int) -> bool:
    """Whether a multiple of `every` (> 0) lies in (steps - step_size, steps]: a periodic
    action is due after an update of `step_size` steps."""
    return every > 0 and steps // every > (steps - step_size) // every


class StopRequest:
    """Ctrl-C as a request honoured between updates (JAX: the update donates the state's
    buffers, so interrupting it would leave no state to checkpoint; SB3: at the next env step,
    `agents.sb3.callbacks.StopOnRequest`). A second Ctrl-C interrupts at once (the newest
    checkpoint on disk stays)."""

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._request)

    def _request(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        print("\nstopping after this update (Ctrl-C again to stop at once)", flush=True)

    def release(self) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


class Experiment:
    """One training run (new or resumed) from its `TrainArgs`; subclasses are the trainers.

    A trainer sets `backend` and implements `setup`, `find_checkpoint`, `train`, `trained_policies`
    and `report_notes`; it may extend `settings` with its own config.json entries.
    """

    backend = "sb3"

    def __init__(self, args: TrainArgs) -> None:
        self.args = resolve_args(args)
        self.args.validate()
        self.seeds = self.seed_list()
        self.run_dir = (Path(self.args.run_dir) if self.args.run_dir else runs.default_run_dir(
            self.args.algo, self.backend, run_task_tag(self.args), self.seeds))
        self.resuming = bool(self.args.resume)
        self.config: dict[str, Any] = runs.read_config(self.run_dir) if self.resuming else {}
        self.hyperparams: dict[str, Any] = (
            self.config["hyperparams"] if self.resuming else load_hyperparams(
                self.args.algo, self.args.env_id, self.args.hyperparams_file,
                self.args.hyperparams))
        self.params = make_params(self.args)
        self.setup()
        if self.resuming:
            self.checkpoint = self.find_checkpoint()
            if self.checkpoint is None:
                raise FileNotFoundError(f"{str(self.run_dir)!r} has no checkpoint to resume")
        else:
            self.checkpoint = None
            if self.run_dir.exists() and any(self.run_dir.iterdir()):
                raise FileExistsError(f"run folder {str(self.run_dir)!r} exists and is not "
                                      f"empty: pass --resume {self.run_dir} or another "
                                      f"--out")
        self.resumed_from = self.checkpoint[1] if self.checkpoint else None

    # -------------------------------------------------------------- the trainer's part
    def seed_list(self) -> list[int]:
        """The seeds this run trains (one; JAX PPO may train several together)."""
        if self.args.seeds is not None:
            raise ValueError(f"--seeds needs --backend jax --algo ppo: {self.args.algo} on "
                             f"{self.backend} trains one seed per run (use --seed)")
        return [self.args.seed]

    def setup(self) -> None:
        """Resolve the trainer's own settings from `self.hyperparams` (may raise ValueError)."""

    def find_checkpoint(self) -> tuple[Path, int] | None:
        """(newest checkpoint, its env step count) of the run folder, None if there is none."""
        raise NotImplementedError

    def train(self) -> str:
        """Train to the end or to Ctrl-C and save; "complete" or "interrupted". A new run
        writes its settings (`write_settings`) before its first update."""
        raise NotImplementedError

    def trained_policies(self) -> dict[str, Any]:
        """Table name -> the saved policies of the final comparison."""
        raise NotImplementedError

    def report_notes(self) -> list[str]:
        """Lines about the run for the final report."""
        return []

    # -------------------------------------------------------------- run folder
    def settings(self) -> dict[str, Any]:
        """config.json of a new run: what every backend records (the trainer adds its own)."""
        args = self.args
        return {"algo": args.algo, "backend": self.backend, "env_id": args.env_id,
                "env": runs.env_identity(self.params), "scenario": args.scenario,
                "seed": self.seeds[0], "seeds": self.seeds,
                "total_timesteps": self.total_timesteps, "hyperparams": self.hyperparams,
                "args": {**dataclasses.asdict(args),
                         "hyperparams_file": runs.portable_path(args.hyperparams_file)},
                "versions": runs.package_versions(),
                "num_timesteps": 0, "status": "started", "train_wall_time_s": 0.0}

    @property
    def total_timesteps(self) -> int:
        """Env steps the run trains for."""
        return int(self.args.total_timesteps or float(self.hyperparams.get("n_timesteps", 1e6)))

    def write_settings(self, folders: list[Path] | None = None) -> None:
        """env_params.json, hyperparams.yml (the hyperparameters config.json records) and
        config.json of a new run (in each folder of `folders`, default the run folder)."""
        self.config = self.settings()
        for folder in folders or [self.run_dir]:
            folder.mkdir(parents=True, exist_ok=True)
            runs.write_json(folder / runs.ENV_PARAMS, runs.env_params_to_dict(self.params))
            (folder / runs.HYPERPARAMS).write_text(
                yaml.safe_dump({self.args.env_id: self.config["hyperparams"]}, sort_keys=False))
        self.write_config()

    def write_config(self) -> None:
        """config.json with the peak memory so far."""
        self.config["peak_memory_mb"] = peak_memory_mb()
        runs.write_json(self.run_dir / runs.CONFIG, self.config)

    def interrupted(self, steps: int, path: Path | None) -> None:
        """Tell how to continue a run stopped by Ctrl-C."""
        print(f"\ninterrupted at {steps} steps: saved {path}; continue with "
              f"python train.py --resume {self.run_dir}", flush=True)

    # -------------------------------------------------------------- the run
    def run(self) -> dict[str, Any]:
        """Train, save, record, compare with the baselines; the run's config dict."""
        started = time.perf_counter()
        status = self.train()
        self.config.update(
            status=status, resumed_from_steps=self.resumed_from,
            train_wall_time_s=float(self.config.get("train_wall_time_s", 0.0))
            + time.perf_counter() - started)
        self.write_config()
        if status == "complete" and self.args.final_eval_episodes > 0:
            self.final_comparison()
            self.write_config()
        return self.config

    def final_comparison(self) -> dict[str, Any]:
        """The trained policies and `args.baselines` on `final_eval_episodes` held-out
        episodes; writes RUN_DIR/report/, records the metrics in config.json, prints the
        table and returns `agents.evaluation.compare.evaluate`'s results."""
        from agents.evaluation.compare import evaluate
        from agents.evaluation.policies import resolve_policies

        args = self.args
        # held-out rows, the scenario's own initial perturbation, a field's whole episodes
        evaluated = dataclasses.replace(
            args, initial_perturbation=1.0,
            episode_steps=None if args.env_id == FIELD_ENV_ID else args.episode_steps)
        params = held_out(self.params if evaluated == args else make_params(evaluated))
        policies = {**self.trained_policies(), **resolve_policies(args.baselines, params)}
        started = time.perf_counter()
        results = evaluate(policies, params,
                           range(HELD_OUT_SEED, HELD_OUT_SEED + args.final_eval_episodes),
                           self.run_dir / runs.REPORT, animate=None if args.animate else [],
                           progress=args.progress_bar, notes=self.report_notes())
        self.config["final_eval_wall_time_s"] = time.perf_counter() - started
        self.config["final_eval"] = {name: {k: m[k] for k in FINAL_EVAL_METRICS}
                                     for name, m in results["metrics"].items()}
        print("\n" + results["table"], flush=True)
        print(f"\nreport: {self.run_dir / runs.REPORT / 'report.md'}", flush=True)
        return results

    def load_policy(self, path: Path) -> Any:
        """A saved policy of this run, checked against its env params."""
        from agents.evaluation.policies import load_trained_policy

        return load_trained_policy(path, self.params)
