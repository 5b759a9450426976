"""The package imports only downward: import-linter contracts of pyproject.toml.

Layers (top to bottom): `hemp_env.wrappers | hemp_env.analysis` (independent of each other) ->
`hemp_env.envs` -> `hemp_env.physics`; nothing under `hemp_env` imports `agents`; the physics
and the functional env import no RL front end or plotting library.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LINT = """
import sys
from importlinter.cli import lint_imports
sys.exit(lint_imports(config_filename="pyproject.toml", no_cache=True, no_logo=True))
"""


def run_linter(root: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", LINT], cwd=root, capture_output=True,
                          text=True, check=False)


def test_import_contracts_are_kept():
    result = run_linter(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "3 kept, 0 broken" in result.stdout


def test_an_upward_import_breaks_the_layer_contract(tmp_path):
    """The contracts can fail: the physics importing the Gymnasium front end is reported."""
    for name in ("hemp_env", "agents"):
        shutil.copytree(ROOT / name, tmp_path / name,
                        ignore=shutil.ignore_patterns("__pycache__", "pretrained"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    params = tmp_path / "hemp_env" / "physics" / "params.py"
    params.write_text(params.read_text() + "\nfrom hemp_env.wrappers import gym_env  # noqa\n")
    result = run_linter(tmp_path)
    assert result.returncode == 1
    assert "hemp_env layers: wrappers and analysis on envs on physics BROKEN" in result.stdout
    assert "hemp_env.physics.params -> hemp_env.wrappers.gym_env" in result.stdout
    assert "the model and the functional env need no RL front end or plotting BROKEN" in (
        result.stdout)
