"""The packages import only downward: import-linter contracts of pyproject.toml.

Layers (top to bottom): `hemp_env.wrappers | hemp_env.analysis` (independent of each other) ->
`hemp_env.envs` -> `hemp_env.physics`, and inside `hemp_env.envs` the tasks: `field` -> `curved`
-> `straight` -> `common` (the shared stages); nothing under `hemp_env` imports `agents`; the
physics and the functional env import no RL front end or plotting library. `agents`: the commands ->
`training | deployment` -> `evaluation` -> `sb3 | jaxrl | tuning` -> `control` -> `common`, control
imports no learning code, and no two siblings at any depth of either package import each
other (no circle anywhere). The JAX training backend runs without SB3 or torch.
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


def copy_project(folder: Path) -> None:
    """The packages' sources and pyproject.toml, copied to `folder` to break a contract."""
    for name in ("hemp_env", "agents"):
        shutil.copytree(ROOT / name, folder / name,
                        ignore=shutil.ignore_patterns("__pycache__", "pretrained"))
    shutil.copy(ROOT / "pyproject.toml", folder)


def test_import_contracts_are_kept():
    result = run_linter(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "7 kept, 0 broken" in result.stdout


def test_an_upward_import_breaks_the_layer_contract(tmp_path):
    """The contracts can fail: the physics importing the Gymnasium front end is reported."""
    copy_project(tmp_path)
    params = tmp_path / "hemp_env" / "physics" / "params.py"
    params.write_text(params.read_text() + "\nfrom hemp_env.wrappers import gym_env  # noqa\n")
    result = run_linter(tmp_path)
    assert result.returncode == 1
    assert "hemp_env layers: wrappers and analysis on envs on physics BROKEN" in result.stdout
    assert "hemp_env.physics.params -> hemp_env.wrappers.gym_env" in result.stdout
    assert "the model and the functional env need no RL front end or plotting BROKEN" in (
        result.stdout)


def test_a_task_importing_a_task_above_it_breaks_the_env_layers(tmp_path):
    """The straight row's core importing the curved row's is reported."""
    copy_project(tmp_path)
    core = tmp_path / "hemp_env" / "envs" / "straight" / "core.py"
    core.write_text(core.read_text() + "\nfrom hemp_env.envs.curved import projection  # noqa\n")
    result = run_linter(tmp_path)
    assert result.returncode == 1
    assert ("hemp_env.envs layers: the field task on the curved row on the straight row on "
            "the shared stages BROKEN") in " ".join(result.stdout.split())
    assert "hemp_env.envs.straight.core -> hemp_env.envs.curved.projection" in result.stdout


def test_agents_upward_imports_and_circles_break_the_contracts(tmp_path):
    """A controller importing a learner, and a circle between two modules of one package,
    are both reported."""
    copy_project(tmp_path)
    mpc = tmp_path / "agents" / "control" / "mpc.py"
    mpc.write_text(mpc.read_text() + "\nfrom agents.jaxrl import apg  # noqa\n")
    episodes = tmp_path / "agents" / "common" / "episodes.py"
    episodes.write_text(episodes.read_text() + "\nfrom agents.common import tasks  # noqa\n")
    result = run_linter(tmp_path)
    assert result.returncode == 1
    assert "control imports no learning code BROKEN" in result.stdout
    assert "agents.control.mpc -> agents.jaxrl.apg" in result.stdout
    assert "no import circle anywhere: siblings at every depth import one way BROKEN" in (
        result.stdout)
    assert "No cycles are allowed in agents.common" in result.stdout


def test_the_jax_backend_imports_no_sb3_or_torch():
    """`train.py --algo apg` and `--backend jax` set their runs up (settings, hyperparameters,
    env params, the trainer's config) without importing stable_baselines3 or torch."""
    code = (
        "import sys\n"
        "from agents.train import parse_args, trainer\n"
        "for argv in (['--algo', 'apg'], ['--backend', 'jax', '--algo', 'ppo']):\n"
        "    args = parse_args(argv + ['--run-dir', 'unused_run_folder'])\n"
        "    trainer(args)(args)\n"
        "from agents.training import apg_experiment, jax_ppo_experiment  # noqa\n"
        "loaded = [m for m in ('stable_baselines3', 'torch') if m in sys.modules]\n"
        "assert not loaded, loaded\n")
    result = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                            text=True, check=False)
    assert result.returncode == 0, result.stderr
