"""Write docs/cli.md, every flag of every command, from the commands' parsers:
`python scripts/cli_docs.py` (`--check`: exit 1 if docs/cli.md is out of date).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs" / "cli.md"
COMMANDS = (("hemp-train", "python train.py", "agents.train"),
            ("hemp-evaluate", "python -m agents.evaluate", "agents.evaluate"),
            ("hemp-matrix", "python -m agents.matrix", "agents.matrix"),
            ("hemp-oracle", "python -m agents.oracle", "agents.oracle"),
            ("hemp-front", "python -m agents.front", "agents.front"),
            ("hemp-tune", "python -m agents.tune", "agents.tune"),
            ("hemp-tune-baselines", "python -m agents.tune_baselines", "agents.tune_baselines"),
            ("hemp-tune-lqi", "python -m agents.tune_lqi", "agents.tune_lqi"),
            ("hemp-export", "python -m agents.export", "agents.export"))
"""(installed command, module command, module with `build_parser`)."""
HEADER = """# Command line

Every command of the project, its installed name (`pip install -e .` puts them on PATH) and
every flag, written from the parsers by `python scripts/cli_docs.py` (a test checks that this
file is up to date). Shared vocabulary (`agents.common.cli`): `--env-id`, `--scenario`, `--row`
(HempHarvesterCurved-v2 only: an error with the straight row), `--aggregate FILE` (a machine's
parameter file), `--episodes`, `--episode-seed` (the first held-out episode; `--seed` is the
training seed of `train` and `tune`; evaluate, matrix, oracle and tune-baselines still accept
`--seed` for the first episode, with a deprecation line), `--out` (train also accepts its old
`--run-dir`, tune its old `--run-dir`), `--progress/--no-progress` (train also accepts
`--progress-bar/--no-progress-bar`), `--reward NAME=VALUE`. Bad input prints one line
`error: ...` and exits with status 2.

Policies (evaluate, matrix): a shipped agent's name (`apg_field`, `apg_hard`, `apg_curved`,
`apg_whole_field`, `ppo_field`, `ppo_hard`, `ppo_curved`), a run folder, a model file (.zip,
.npz) in one, `module:Class` (an importable class constructed with the env params, or an object
with SB3's `predict`), `NAME=SPEC` to name one in the tables, or a classical controller
(`fixed:DEG`, `calibrated`, `lqr`, `lqi`, `mpc`, `stanley`, `stanley_header`, `pure_pursuit`,
`pure_pursuit_header`).
"""


def _cell(text: object) -> str:
    return " ".join(str(text).split()).replace("|", "\\\\|")


def flag_table(parser: argparse.ArgumentParser) -> list[str]:
    """Markdown rows of every argument of `parser`: flags, default, choices, help."""
    lines = ["| flag | default | choices | meaning |", "|---|---|---|---|"]
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction) or action.help == argparse.SUPPRESS:
            continue
        names = ", ".join(f"`{s}`" for s in action.option_strings) or f"`{action.dest}`"
        default = action.default
        shown = ("" if default in (None, argparse.SUPPRESS) else
                 " ".join(map(str, default)) if isinstance(default, list) else default)
        choices = ", ".join(map(str, action.choices)) if action.choices else ""
        meaning = (action.help or "") % {"default": default}
        lines.append(f"| {names} | {_cell(shown)} | {_cell(choices)} | {_cell(meaning)} |")
    return lines


def render() -> str:
    """The text of docs/cli.md."""
    parts = [HEADER]
    for installed, command, module in COMMANDS:
        parser = importlib.import_module(module).build_parser()
        description = (parser.description or "").strip().splitlines()[0]
        parts += [f"## `{installed}` ({command})", "", _cell(description), "",
                  *flag_table(parser), ""]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    args = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    args.add_argument("--check", action="store_true", help="only check docs/cli.md")
    check = args.parse_args(argv).check
    text = render()
    if check:
        current = DOCS.read_text() if DOCS.is_file() else ""
        if current != text:
            print(f"{DOCS} is out of date: run python scripts/cli_docs.py", file=sys.stderr)
            return 1
        return 0
    DOCS.write_text(text)
    print(f"wrote {DOCS}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
