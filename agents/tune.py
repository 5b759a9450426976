"""Hyperparameter tuning of PPO on the JAX backend with Optuna, as rl-zoo does it.

    python -m agents.tune --trials 40 --steps 500000                 # study in runs/tune_.../
    python -m agents.tune --storage journal.log --study ppo_field --trials 10   # one worker
    python -m agents.tune --storage sqlite:///shared.db --study ppo_field      # another
    python -m agents.tune --reward header_weight=0.6 --tune-reward --aggregate my_machine.toml

Every trial samples PPO hyperparameters (`sample_ppo`: learning rate, rollout length, batch size,
epochs, discount, GAE lambda, clip range, entropy bonus, initial log-std, network size; with
`--tune-reward`, also the header term's kernel scale of the env reward; `--reward NAME=VALUE`
fixes reward fields as in train.py), trains one seed with
`agents.jaxrl` (the whole update jitted; `--steps` env steps), and evaluates the deterministic
policy `--evals` times during training on `--episodes` held-out episodes (seeds
`agents.common.episodes.TUNE_SEED` + i, disjoint from training, from the periodic evaluation's and
from the final evaluation's). The objective, minimised, is the mean header RMS (m) plus 1 per
terminated episode's share (a policy that leaves the corridor loses to any that does not). Optuna's
TPE sampler proposes trials and its median pruner stops a trial whose intermediate objective is
worse than the median of earlier trials at the same step.

Every input (scenario, row, machine file, reward names, storage) is checked before a study
is created or opened (`check_inputs`). The study is stored in SQLite under the run folder by
default (`study.db`); `--storage` takes
any Optuna storage URL (`sqlite:///path.db`, `postgresql://...`) or a journal file path (a file
several processes, or machines on a shared file system, can append to safely), so several
worker processes work on one study: each runs `--trials` trials of the study named `--study`
(created by the first). The run folder gets `best.json` (the best trial's value and its
hyperparameter overrides, ready for `train.py --backend jax --hyperparams ...`) and
`trials.csv`.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.cli import (
    HelpFormatter,
    add_episodes,
    add_out,
    add_progress,
    add_reward,
    add_task,
    fail,
    reward_overrides,
    task_row,
)
from agents.common.episodes import TUNE_SEED
from agents.common.tasks import task_params, training_params
from agents.common.watchdog import beat, watched

STORAGE_SCHEMES = ("sqlite", "postgresql", "mysql")
"""URL schemes of `--storage` (any other value is a journal file path)."""


def sample_ppo(trial: Any, n_envs: int, tune_reward: bool) -> tuple[list[str], float | None]:
    """Hyperparameter overrides (`KEY=VALUE` for `agents.common.hyperparams.apply_override`) and,
    with `tune_reward`, the reward's header kernel scale (m) of one trial."""
    n_steps = trial.suggest_categorical("n_steps", [64, 128, 256, 512])
    batches = [b for b in (256, 512, 1024, 2048) if (n_envs * n_steps) % b == 0]
    batch_size = trial.suggest_categorical(f"batch_size_{n_envs * n_steps}", batches)
    lr = trial.suggest_float("learning_rate", 5e-5, 2e-3, log=True)
    width = trial.suggest_categorical("width", [64, 128, 256])
    overrides = [
        f"n_steps={n_steps}", f"batch_size={batch_size}", f"learning_rate=lin_{lr:.3e}",
        f"n_epochs={trial.suggest_categorical('n_epochs', [5, 10, 20])}",
        f"gamma={trial.suggest_categorical('gamma', [0.98, 0.99, 0.995, 0.999])}",
        f"gae_lambda={trial.suggest_categorical('gae_lambda', [0.9, 0.95, 0.98])}",
        f"clip_range={trial.suggest_categorical('clip_range', [0.1, 0.2, 0.3])}",
        f"ent_coef={trial.suggest_float('ent_coef', 1e-8, 1e-2, log=True):.3e}",
        f"policy_kwargs.log_std_init={trial.suggest_float('log_std_init', -2.5, 0.0):.3f}",
        f"policy_kwargs.net_arch={{pi: [{width}, {width}], vf: [{width}, {width}]}}",
    ]
    scale = (trial.suggest_categorical("header_scale", [0.02, 0.03, 0.05, 0.1])
             if tune_reward else None)
    return overrides, scale


def objective_value(header_rms: np.ndarray, terminated: np.ndarray) -> float:
    """Mean header RMS (m) plus the share of terminated episodes."""
    return float(np.mean(header_rms) + np.mean(terminated))


class Objective:
    """One Optuna trial: train JAX PPO with the sampled hyperparameters, report and prune."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args

    def __call__(self, trial: Any) -> float:
        import jax
        import optuna

        from agents.common.hyperparams import apply_override, load_hyperparams
        from agents.jaxrl.config import PPOConfig
        from agents.jaxrl.evaluation import HeldOutEvaluator
        from agents.jaxrl.parallel import seed_keys
        from agents.jaxrl.ppo import PPOTrainer

        args = self.args
        overrides, scale = sample_ppo(trial, args.n_envs, args.tune_reward)
        hyperparams = load_hyperparams("ppo", args.env_id)
        for text in (*overrides, f"n_timesteps={args.steps}", f"n_envs={args.n_envs}"):
            apply_override(hyperparams, text)
        config = PPOConfig.from_hyperparams(hyperparams)
        reward = {**(reward_overrides(args.reward) or {}),
                  **({"header_scale": scale} if scale is not None else {})}
        params, held_out = task_params_of(args, reward or None)
        trainer = PPOTrainer(config, params, n_seeds=1)
        state = jax.jit(trainer.init)(seed_keys([args.seed]))
        update = jax.jit(trainer.update)
        evaluate = HeldOutEvaluator(config, held_out, args.episodes, args.episode_seed)
        per_update = config.n_envs * config.n_steps
        n_updates = max(1, args.steps // per_update)
        checkpoints = sorted({max(1, round(n_updates * (k + 1) / args.evals))
                              for k in range(args.evals)})
        trial.set_user_attr("overrides", overrides)
        trial.set_user_attr("header_scale", scale)
        value = float("inf")
        for done in range(1, n_updates + 1):
            beat()
            state, _ = update(state)
            if done in checkpoints:
                result = evaluate(state.params, state.obs_moments)
                value = objective_value(result["header_rms"], result["terminated"])
                trial.report(value, done * per_update)
                if trial.should_prune():
                    raise optuna.TrialPruned()
        return value


def task_params_of(args: argparse.Namespace, reward: dict[str, float] | None) -> tuple[Any, Any]:
    """(training params with `reward`, held-out evaluation params) of the tuned task."""
    row = task_row(args.env_id, args.row)
    return (training_params(args.env_id, args.scenario, row, aggregate=args.aggregate,
                            reward=reward),
            task_params(args.env_id, args.scenario, row, aggregate=args.aggregate))


def check_inputs(args: argparse.Namespace) -> None:
    """`ValueError` for the first bad input, before any study or folder is created: counts,
    the task (scenario, row, machine file), reward names and values, the storage."""
    for name in ("trials", "steps", "n_envs", "evals", "episodes"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1")
    task_params_of(args, reward_overrides(args.reward))
    if args.storage and "://" in args.storage:
        scheme = args.storage.split("://", 1)[0].split("+", 1)[0]
        if scheme not in STORAGE_SCHEMES:
            raise ValueError(f"--storage {args.storage!r}: unknown URL scheme {scheme!r}; "
                             f"valid: {list(STORAGE_SCHEMES)} or a journal file path")
    elif args.storage and Path(args.storage).is_dir():
        raise ValueError(f"--storage {args.storage!r} is a folder: give a journal file path "
                         f"or a storage URL")
    try:
        import optuna  # noqa: F401
    except ImportError as err:
        raise ValueError("agents.tune needs optuna: pip install -e '.[tune]'") from err


def open_study(storage: str, study_name: str, seed: int) -> Any:
    """The study on `storage` (a URL, or a journal file path), created if missing; TPE
    sampler (seeded per process) and median pruner."""
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    if "://" in storage:
        backend: Any = storage
    else:
        Path(storage).parent.mkdir(parents=True, exist_ok=True)
        backend = JournalStorage(JournalFileBackend(storage))
    sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=5)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=3, n_warmup_steps=0)
    return optuna.create_study(study_name=study_name, storage=backend, direction="minimize",
                               sampler=sampler, pruner=pruner, load_if_exists=True)


def write_results(study: Any, run_dir: Path) -> None:
    """`best.json` and `trials.csv` of the study (all workers' trials)."""
    import optuna

    run_dir.mkdir(parents=True, exist_ok=True)
    trials = study.get_trials(deepcopy=False)
    with (run_dir / "trials.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["number", "state", "value", "duration_s", "params"])
        for t in trials:
            duration = t.duration.total_seconds() if t.duration else ""
            writer.writerow([t.number, t.state.name, t.value, duration, json.dumps(t.params)])
    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    if complete:
        best = min(complete, key=lambda t: t.value)
        (run_dir / "best.json").write_text(json.dumps({
            "number": best.number, "value": best.value, "params": best.params,
            "hyperparams": best.user_attrs.get("overrides"),
            "header_scale": best.user_attrs.get("header_scale")}, indent=2) + "\n")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m agents.tune", description=__doc__.split(
        "\n\n")[0], formatter_class=HelpFormatter)
    parser.add_argument("--trials", type=int, default=20, help="trials run by this worker")
    parser.add_argument("--steps", type=int, default=500_000, help="env steps per trial")
    parser.add_argument("--n-envs", type=int, default=32, help="parallel envs per trial")
    parser.add_argument("--evals", type=int, default=4,
                        help="intermediate evaluations per trial (the pruner's steps)")
    add_episodes(parser, 20, TUNE_SEED, seed_alias=False)
    add_task(parser)
    add_reward(parser)
    parser.add_argument("--tune-reward", action="store_true",
                        help="also tune the reward's header kernel scale")
    parser.add_argument("--seed", type=int, default=0, help="training seed of every trial")
    add_out(parser, None, "output folder (default runs/tune_<study>)", aliases=("--run-dir",))
    add_progress(parser, default=False)
    parser.add_argument("--study", default="ppo_field", help="study name")
    parser.add_argument("--storage", default=None,
                        help="Optuna storage URL or journal file (default: sqlite under the "
                             "run folder)")
    parser.add_argument("--sampler-seed", type=int, default=None,
                        help="TPE seed of this worker (default: from the clock)")
    return parser


@watched("agents.tune")
def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        check_inputs(args)
    except (ValueError, FileNotFoundError) as err:
        return fail(err)
    run_dir = Path(args.out or f"runs/tune_{args.study}")
    run_dir.mkdir(parents=True, exist_ok=True)
    storage = args.storage or f"sqlite:///{(run_dir / 'study.db').resolve()}"
    seed = args.sampler_seed if args.sampler_seed is not None else time.time_ns() % 2**31
    study = open_study(storage, args.study, seed)
    study.optimize(Objective(args), n_trials=args.trials, gc_after_trial=True,
                   show_progress_bar=args.progress)
    write_results(study, run_dir)
    best = json.loads((run_dir / "best.json").read_text()) if (
        run_dir / "best.json").is_file() else None
    print(f"study {args.study!r}: {len(study.trials)} trials; best "
          f"{best['value']:.4f} (trial {best['number']})" if best else "no complete trial")
    return 0


if __name__ == "__main__":
    sys.exit(main())
