"""`python train.py`: train an agent to steer the hemp harvesting aggregate and compare it with
the baselines.

    python train.py                       # the recommended agent: APG residual on LQI, 'typical'
    python train.py --recipe apg_curved     # the settings of a shipped agent (RECIPES)
    python train.py --algo ppo            # SB3 PPO with agents/hyperparams/ppo.yml
    python train.py --algo sac --seed 1 --hyperparams learning_rate=1e-4 batch_size=512
    python train.py --resume runs/apg_typical_seed0 --total-timesteps 4000000
    python train.py --help

The command line only: the parser (one flag per field of
`agents.training.settings.TrainArgs`), the choice of trainer and `main`. The run itself is the
experiment skeleton `agents.training.experiment` with the trainer of the backend and algorithm:
`agents.training.sb3_experiment` (stable-baselines3 PPO, SAC, TD3),
`agents.training.jax_ppo_experiment` (JAX PPO), `agents.training.apg_experiment` (APG). Ctrl-C
saves a checkpoint that `--resume RUN_DIR` continues from.
At the end the final model is evaluated against the baselines on `final_eval_episodes`
held-out episodes; the report goes to RUN_DIR/report/ and the table is printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from agents.common import runs
from agents.common.cli import add_old_name, fail, scenario_arg
from agents.common.watchdog import watched
from agents.training.settings import TrainArgs, recipe_args

if TYPE_CHECKING:
    from agents.training.experiment import Experiment

__all__ = ["TrainArgs", "build_parser", "main", "parse_args", "train", "trainer"]


def former_recipe_name(name: str) -> str:
    """`--recipe NAME`: the shipped agent's name for a former one (`FORMER_NAMES`)."""
    from agents.evaluation.policies import FORMER_NAMES

    return FORMER_NAMES.get(name, name)


def build_parser() -> argparse.ArgumentParser:
    """The `train.py` command line, one flag per `TrainArgs` field."""
    parser = argparse.ArgumentParser(
        prog="python train.py",
        description="Train an agent to steer the hemp harvesting aggregate along its row, then "
                    "compare it with fixed-angle and classical baselines on held-out episodes.",
        epilog="Hyperparameters: agents/hyperparams/{apg,ppo,sac,td3}.yml. Run folder contents: "
               "see agents/common/runs.py. Every flag: docs/cli.md. Exit status 2 on bad input, "
               "130 after Ctrl-C.")
    for f in dataclasses.fields(TrainArgs):
        flags = [f.metadata.get("flag", "--" + f.name.replace("_", "-"))]
        aliases = f.metadata.get("aliases", ())  # old names: accepted, not shown
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        kind = f.type if isinstance(f.type, str) else str(f.type)
        text = f.metadata["help"]
        extra = {k: f.metadata[k] for k in ("choices", "metavar") if k in f.metadata}
        if default not in (None, []) and kind != "bool":
            shown = " ".join(default) if isinstance(default, list) else default
            text += f" (default: {shown})"
        if kind == "bool":
            parser.add_argument(*flags, dest=f.name, action=argparse.BooleanOptionalAction,
                                default=default,
                                help=text + f" (default: {'on' if default else 'off'})")
            for alias in aliases:
                parser.add_argument(alias, dest=f.name, action=argparse.BooleanOptionalAction,
                                    default=default, help=argparse.SUPPRESS)
        elif "list" in kind:
            parser.add_argument(*flags, dest=f.name, nargs=f.metadata.get("nargs", "*"),
                                default=default, help=text, **extra)
        else:
            convert = int if "int" in kind else float if "float" in kind else str
            if f.name == "recipe":  # a former agent name trains today's agent
                convert = former_recipe_name
            if f.name == "scenario":  # a former scenario name (field) is read as today's
                convert = scenario_arg
            parser.add_argument(*flags, dest=f.name, type=convert, default=default, help=text,
                                **extra)
            for alias in aliases:
                add_old_name(parser, alias, flags[0], f.name, type=convert)
    return parser


def parse_args(argv: Sequence[str] | None = None) -> TrainArgs:
    """`TrainArgs` from the command line `argv` (default: `sys.argv[1:]`); with `--recipe
    NAME` the shipped agent's settings, overridden by the flags given."""
    parser = build_parser()
    args = vars(parser.parse_args(argv))
    if args["recipe"] is None:
        return TrainArgs(**args)
    for action in parser._actions:
        action.default = argparse.SUPPRESS
    given = vars(parser.parse_args(argv))
    return TrainArgs(**{**recipe_args(args["recipe"]), **given})


def trainer(args: TrainArgs) -> type[Experiment]:
    """The trainer of the run's backend and algorithm (a resumed run's own); without
    `--backend`, apg runs on the jax backend and ppo, sac, td3 on sb3."""
    if args.resume:
        stored = runs.read_config(args.resume)
        args.backend, args.algo = stored.get("backend", "sb3"), stored.get("algo", args.algo)
    args.backend = args.resolved_backend
    if args.backend != "jax":
        from agents.training.sb3_experiment import SB3Experiment

        return SB3Experiment
    if args.algo == "apg":
        from agents.training.apg_experiment import APGExperiment

        return APGExperiment
    from agents.training.jax_ppo_experiment import JaxPPOExperiment

    return JaxPPOExperiment


def train(args: TrainArgs) -> dict[str, Any]:
    """Run (or resume) training and the final comparison; returns the run's config dict."""
    return trainer(args)(args).run()


@watched("train.py")
def main(argv: Sequence[str] | None = None) -> int:
    """`train.py` entry point: exit code 0 when training completed, 130 after Ctrl-C (a
    checkpoint saved), 2 with a one-line message for bad input."""
    os.environ.setdefault("TF_CPP_MIN_LOG_LEVEL", "2")
    try:
        args = parse_args(argv)
    except SystemExit as stop:  # --help, or argparse's own error line
        return int(stop.code or 0)
    try:
        config = train(args)
    except (ValueError, FileNotFoundError, FileExistsError) as err:
        return fail(err)
    summary = {k: config.get(k) for k in ("status", "num_timesteps", "train_wall_time_s",
                                          "peak_memory_mb")}
    print(json.dumps(summary), flush=True)
    return 0 if config["status"] == "complete" else 130


if __name__ == "__main__":
    sys.exit(main())
