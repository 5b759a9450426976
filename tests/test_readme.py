"""The README runs as written: its Python blocks execute, its command lines parse, and it stays
a page a newcomer reads (about 250 lines, two commands)."""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()
BLOCKS = re.findall(r"```(\w+)\n(.*?)```", README, flags=re.S)
PYTHON = [code for lang, code in BLOCKS if lang == "python"]
COMMANDS = [line.split("  #")[0].strip() for lang, code in BLOCKS if lang == "bash"
            for line in code.splitlines() if "python" in line and not line.startswith("#")]


def test_readme_is_short_and_gives_two_commands():
    assert len(README.splitlines()) <= 260
    two = README.split("## Two commands", 1)[1].split("\n## ", 1)[0]
    lines = [line for line in re.findall(r"```bash\n(.*?)```", two, flags=re.S)[0].splitlines()
             if line and not line.startswith("#")]
    assert lines == ["bash scripts/setup.sh && .venv/bin/python train.py --recipe apg_field",
                     "bash scripts/setup.sh && .venv/bin/python -m pytest"]
    assert "python -m pytest" in (ROOT / ".ci" / "run").read_text()


@pytest.mark.parametrize("index", [
    pytest.param(i, marks=pytest.mark.slow) if "onnx" in code else i  # an export: ~20 s
    for i, code in enumerate(PYTHON)])
def test_python_blocks_run_as_written(index, tmp_path):
    result = subprocess.run([sys.executable, "-c", PYTHON[index]], cwd=tmp_path,
                            capture_output=True, text=True, timeout=600, check=False,
                            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin",
                                 "XLA_FLAGS": os.environ["XLA_FLAGS"]})
    assert result.returncode == 0, result.stderr[-3000:]


def parse_command(command: str) -> None:
    """Parse a command line with the command's own parser (nothing is trained or written)."""
    words = shlex.split(command.split("&&")[-1])
    while words and re.match(r"[A-Za-z_]\w*=", words[0]):  # leading VAR=value assignments
        words.pop(0)
    words = [w for w in words if not w.endswith(("python", "python3"))]
    if words[:1] == ["train.py"]:
        from agents.train import parse_args

        parse_args(words[1:])
    elif words[:1] == ["-m"] and words[1].startswith("agents."):
        module = importlib.import_module(words[1])
        module.build_parser().parse_args(words[2:])
    elif words[:2] == ["-m", "hemp_env.analysis"]:
        from hemp_env.analysis.cli import _parser

        _parser().parse_args(words[2:])
    elif words[:2] == ["-m", "hemp_env.analysis.paper"]:
        from hemp_env.analysis.paper import build_parser

        build_parser().parse_args(words[2:])
    elif words[:2] == ["-m", "pytest"]:
        pass
    elif words[0].startswith("scripts/") and words[0].endswith(".py"):
        spec = importlib.util.spec_from_file_location("script", ROOT / words[0])
        script = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(script)
        script.build_parser().parse_args(words[1:])
    else:
        raise AssertionError(f"unknown command: {command!r}")


def test_command_lines_parse():
    assert len(COMMANDS) >= 8
    for command in COMMANDS:
        if "pip install" in command:
            continue
        parse_command(command)
