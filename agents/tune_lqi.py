"""Tune LQI's gains by gradient through the simulator and write the `lqi_tuned` baseline's file.

    python -m agents.tune_lqi --task straight_field --gnss-faults   # the shipped entries
    python -m agents.tune_lqi --task curved --gnss-faults           # (into the shipped file)
    python -m agents.tune_lqi --task straight_hard --n-envs 16 --updates 20 --learning-rate 0.02 \
        --gnss-faults
    python -m agents.tune_lqi --task curved --updates 10 --out runs/lqi_tuned.json   # no faults

Each task (`agents.control.lqi_tuned.GAIN_TASKS`: straight `typical`, straight `hard`, curved
random rows from the training pool) tunes the gain factors of `agents.tuning.lqi` on the
training episodes of seeds `--seed` + i (i < `--episodes`) and keeps the factors with the lowest
objective on the validation episodes `agents.common.episodes.VALIDATION_SEED` + i; no held-out
episode is played; with `--gnss-faults` every episode has the GNSS fault process and the law
steers on dead reckoning, as the fix-aware baseline plays (the shipped factors are tuned so).
The task's entry of `--out` (other tasks' entries are kept) holds the factors, the config,
whether faults were on, the seeds, LQI's and the tuned objective, header RMS and steering-rate
RMS on both sets, and the wall time.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from agents.common.cli import HelpFormatter, add_gnss_faults, add_progress, fail
from agents.common.episodes import VALIDATION_SEED
from agents.common.tasks import ENV_IDS, training_params
from agents.common.watchdog import watched
from agents.control.lqi_tuned import GAIN_TASKS, TUNED_GAINS
from agents.tuning.lqi import LQITuner, LQITuningConfig


def tune_task(task: str, config: LQITuningConfig, episodes: int, validation: int,
              seed: int = 0, episode_duration: float | None = None, progress: bool = True,
              gnss_faults: bool = False) -> dict[str, Any]:
    """Tune the task's gain factors (`gnss_faults`: on episodes through the GNSS fix faults,
    the law on dead reckoning); its entry of the gains file."""
    if task not in GAIN_TASKS:
        raise ValueError(f"unknown task {task!r}; valid: {sorted(GAIN_TASKS)}")
    env_id = ENV_IDS[1] if task == "curved" else ENV_IDS[0]
    options: dict[str, Any] = {"gnss_faults": gnss_faults, "observe_fix_quality": gnss_faults}
    if episode_duration is not None:
        options["episode_duration"] = episode_duration
    params = training_params(env_id, GAIN_TASKS[task], "random", **options)
    training = list(range(seed, seed + episodes))
    validation_seeds = list(range(VALIDATION_SEED, VALIDATION_SEED + validation))
    tuner = LQITuner(params, config, training, validation_seeds)
    result = tuner.run(seed, print if progress else None)
    return {"env_id": env_id, "scenario": GAIN_TASKS[task],
            "row": "random (training pool)" if task == "curved" else None,
            "episode_duration_s": episode_duration, "gnss_faults": gnss_faults,
            "training_seeds": training,
            "validation_seeds": validation_seeds, "config": vars(config), **result}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m agents.tune_lqi",
                                     description=__doc__.split("\n")[0],
                                     formatter_class=HelpFormatter)
    parser.add_argument("--task", default="straight_field", choices=sorted(GAIN_TASKS),
                        help="the task to tune")
    parser.add_argument("--episodes", type=int, default=16,
                        help="training episodes (seeds --seed + i)")
    parser.add_argument("--validation-episodes", type=int, default=8,
                        help=f"validation episodes (seeds {VALIDATION_SEED} + i)")
    parser.add_argument("--seed", type=int, default=0,
                        help="first training episode seed and the minibatch order's seed")
    parser.add_argument("--n-envs", type=int, default=LQITuningConfig.n_envs,
                        help="training episodes per gradient step")
    parser.add_argument("--updates", type=int, default=LQITuningConfig.n_updates,
                        help="gradient steps")
    parser.add_argument("--learning-rate", type=float, default=LQITuningConfig.learning_rate,
                        help="Adam's step on the log gain factors")
    parser.add_argument("--steering-weight", type=float,
                        default=LQITuningConfig.steering_weight,
                        help="weight of the mean squared steering rate ((rad/s)^2) against "
                             "the header MSE (m^2)")
    parser.add_argument("--eval-every", type=int, default=LQITuningConfig.eval_every,
                        help="updates between validations")
    parser.add_argument("--episode-duration", type=float, default=None,
                        help="episode length (s; default the env's)")
    parser.add_argument("--out", default=None,
                        help="gains file to write the task's entry into (default: the "
                             "shipped file)")
    add_gnss_faults(parser)
    add_progress(parser)
    return parser


@watched("agents.tune_lqi")
def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.episodes < 1 or args.validation_episodes < 1:
            raise ValueError("--episodes and --validation-episodes must be >= 1")
        config = LQITuningConfig(n_envs=args.n_envs, n_updates=args.updates,
                                 learning_rate=args.learning_rate,
                                 steering_weight=args.steering_weight,
                                 eval_every=args.eval_every)
        entry = tune_task(args.task, config, args.episodes, args.validation_episodes,
                          args.seed, args.episode_duration, args.progress,
                          args.gnss_faults)
    except (ValueError, FileNotFoundError) as err:
        return fail(err)
    out = Path(args.out) if args.out is not None else TUNED_GAINS
    data = json.loads(out.read_text()) if out.is_file() else {}
    data.setdefault("tasks", {})[args.task] = entry
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(data, indent=1) + "\n")
    for name in ("lqi", "tuned"):
        for split, s in entry[name].items():
            print(f"{name} {split}: objective {s['objective']:.4g}, header RMS "
                  f"{100 * s['header_rms']:.3f} cm, steering rate RMS "
                  f"{s['rate_rms'] * 57.29578:.2f} deg/s, terminated {s['terminated']:.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
