"""Ship a finished run folder as a shipped agent: copy what loading, `--recipe` and the report
need into `agents/pretrained/NAME/`, with the config's paths made the project's own.

    python scripts/ship_run.py runs/ppo_hard ppo_hard

Copied: the final and best models (and their VecNormalize statistics), config.json,
env_params.json, hyperparams.yml, evaluations.npz / progress.csv and report/ (checkpoints and
TensorBoard logs stay behind). In config.json the run's folder becomes the shipped one and the
settings that named files outside it (`recipe`, `hyperparams_file`) are cleared: the shipped
folder's own hyperparams.yml is the recipe's.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FILES = ("model.zip", "best_model.zip", "vecnormalize.pkl", "best_vecnormalize.pkl",
         "model.npz", "best_model.npz", "config.json", "env_params.json", "hyperparams.yml",
         "evaluations.npz", "progress.csv")


def ship(run_dir: Path, name: str) -> Path:
    """Copy `run_dir` to agents/pretrained/`name` (refused if it exists); the new folder."""
    target = ROOT / "agents" / "pretrained" / name
    if target.exists():
        raise FileExistsError(f"{target} exists: remove it first to ship {run_dir} over it")
    config = json.loads((run_dir / "config.json").read_text())
    if config.get("status") != "complete":
        raise ValueError(f"{run_dir} has not completed its training (status "
                         f"{config.get('status')!r})")
    target.mkdir(parents=True)
    for file in FILES:
        if (run_dir / file).is_file():
            shutil.copy2(run_dir / file, target / file)
    if (run_dir / "report").is_dir():
        shutil.copytree(run_dir / "report", target / "report")
    config["args"].update(run_dir=f"agents/pretrained/{name}", recipe=None,
                          hyperparams_file=None, progress_bar=False)
    (target / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    return target


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path, help="the finished run folder")
    parser.add_argument("name", help="the shipped agent's name (its folder)")
    args = parser.parse_args()
    try:
        print(ship(args.run_dir, args.name))
    except (ValueError, FileExistsError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
