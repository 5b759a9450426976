"""Grid search of the Stanley and pure-pursuit gains on training seeds of a scenario.

    python -m agents.tune_baselines                 # typical scenario, 16 tuning episodes
    python -m agents.tune_baselines --episodes 32 --out runs/tuning.json

Every candidate plays the same `agents.common.episodes.BASELINE_TUNING_SEED` + i episodes (disjoint
from the periodic and final evaluation seeds); the gains with the highest mean return of the env
reward, among candidates without a terminated episode, are the defaults of
`agents.control.baselines`. The reward is the objective the trained agents and the LQR weights use
too. Prints one line per candidate (header RMS, terminations, mean return) and the choice per
controller and target.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from agents.common.cli import HelpFormatter, add_episodes, add_out, add_progress, add_task, fail
from agents.common.episodes import BASELINE_TUNING_SEED
from agents.common.watchdog import watched

GRIDS: dict[str, dict[str, tuple[float, ...]]] = {
    "stanley": {"k_heading": (0.5, 1.0, 1.5, 2.0, 3.0), "k_cross": (0.3, 0.6, 1.0, 1.5, 2.0,
                                                                     3.0)},
    "pure_pursuit": {"lookahead_time": (0.75, 1.0, 1.5, 2.0, 3.0),
                     "lookahead_min": (1.0, 1.5, 2.0, 3.0, 4.0)},
}
"""Candidate gains per controller (full factorial)."""


def tune(scenario: str = "typical", episodes: int = 16, progress: bool = True,
         episode_seed: int = BASELINE_TUNING_SEED, aggregate: str | None = None
         ) -> dict[str, Any]:
    """Run the grid for both controllers and both targets (on the machine of the parameter
    file `aggregate`, default the default one); returns every score and the best."""
    from agents.control.baselines import PurePursuit, Stanley
    from agents.evaluation.metrics import policy_metrics
    from agents.evaluation.rollout import run_episodes
    from hemp_env.envs.common.env_params import make_env_params

    params = make_env_params(scenario, aggregate=aggregate)
    seeds = list(range(episode_seed, episode_seed + episodes))
    classes = {"stanley": Stanley, "pure_pursuit": PurePursuit}
    scores: list[dict[str, Any]] = []
    best: dict[str, dict[str, Any]] = {}
    for (name, grid), target in itertools.product(GRIDS.items(), ("tractor", "header")):
        keys = list(grid)
        for values in itertools.product(*(grid[k] for k in keys)):
            gains = dict(zip(keys, values, strict=True))
            policy = classes[name](params, target, **gains)
            m = policy_metrics(run_episodes(policy, params, seeds))
            row = {"controller": name, "target": target, **gains,
                   "header_rms_m": m["header_rms_m"], "terminated": m["terminated"],
                   "mean_return": m["mean_return"]}
            scores.append(row)
            if progress:
                print(json.dumps(row), flush=True)
            label = f"{name}_{target}"
            if m["terminated"] == 0 and (label not in best
                                         or row["mean_return"] > best[label]["mean_return"]):
                best[label] = row
    return {"scenario": scenario, "seeds": seeds, "scores": scores, "best": best}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m agents.tune_baselines",
                                     description=__doc__.split("\n")[0],
                                     formatter_class=HelpFormatter)
    add_task(parser, env_id=False, row=False)
    add_episodes(parser, 16, BASELINE_TUNING_SEED)
    add_out(parser, None, "write all scores to this JSON file")
    add_progress(parser)
    return parser


@watched("agents.tune_baselines")
def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.episodes < 1:
            raise ValueError("--episodes must be >= 1")
        result = tune(args.scenario, args.episodes, args.progress, args.episode_seed,
                      args.aggregate)
    except (ValueError, FileNotFoundError) as err:
        return fail(err)
    for label, row in result["best"].items():
        print(f"best {label}: {row}")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    return 0 if result["best"] else 1


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    sys.exit(main())
