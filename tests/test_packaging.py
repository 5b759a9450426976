"""The wheel built from pyproject.toml: every module, the package data, the commands.

The wheel is built once (pip, no build isolation: the test venv has setuptools) and unpacked
into a folder that is put first on `PYTHONPATH` of fresh interpreters started outside the
checkout, so that what they import is the wheel's content, not the source tree.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = {"hemp-train": "agents.train:main", "hemp-evaluate": "agents.evaluate:main",
           "hemp-analysis": "hemp_env.analysis.cli:main",
           "hemp-paper": "hemp_env.analysis.paper:main"}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built from a copy of the sources (setuptools writes build/ next to them)."""
    source = tmp_path_factory.mktemp("source")
    for name in ("hemp_env", "agents"):
        shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(ROOT / name, source)
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation",
                    "--quiet", "-w", str(out), str(source)], check=True, capture_output=True)
    (path,) = out.glob("hemp_env-*.whl")
    return path


@pytest.fixture(scope="module")
def unpacked(wheel, tmp_path_factory) -> Path:
    target = tmp_path_factory.mktemp("site")
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(target)
    return target


def test_wheel_holds_every_module_and_the_package_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    sources = {str(p.relative_to(ROOT)) for package in ("hemp_env", "agents")
               for p in (ROOT / package).rglob("*.py")}
    assert sources <= names, sorted(sources - names)
    data = {f"agents/hyperparams/{algo}.yml" for algo in ("ppo", "sac", "td3", "apg")}
    data |= {f"agents/pretrained/{run}/{name}" for run in ("apg_field", "apg_hard",
                                                          "apg_v1_random")
             for name in ("model.npz", "config.json", "env_params.json")}
    data |= {f"agents/pretrained/ppo_field/{name}" for name in (
        "model.zip", "best_model.zip", "vecnormalize.pkl", "config.json", "env_params.json",
        "hyperparams.yml", "report/report.md")}
    assert data <= names, sorted(data - names)
    assert not any(n.startswith(("tests/", "benchmarks/", "docs/")) for n in names)
    (entry_points,) = [n for n in names if n.endswith(".dist-info/entry_points.txt")]
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    for script, target in SCRIPTS.items():
        assert f"{script} = {target}" in text


def run_from_wheel(unpacked: Path, code: str) -> str:
    env = {**os.environ, "PYTHONPATH": str(unpacked)}
    result = subprocess.run([sys.executable, "-c", code], cwd=unpacked.parent, env=env,
                            capture_output=True, text=True, check=False)
    assert result.returncode == 0, result.stderr
    return result.stdout


def test_installed_package_finds_its_defaults_and_shipped_agent(unpacked):
    out = run_from_wheel(unpacked, f"""
import agents, hemp_env
from pathlib import Path
root = Path({str(unpacked)!r})
assert Path(agents.__file__).is_relative_to(root), agents.__file__
assert Path(hemp_env.__file__).is_relative_to(root), hemp_env.__file__
from agents.common.hyperparams import load_hyperparams
from agents.evaluation.policies import PRETRAINED
from agents.common.runs import read_config
print(load_hyperparams("ppo", "HempHarvester-v0")["n_envs"])
assert Path(PRETRAINED).is_relative_to(root) and (PRETRAINED / "model.zip").is_file()
print(read_config(PRETRAINED)["algo"])
""")
    assert out.split() == ["32", "ppo"]


@pytest.mark.parametrize("module", ["agents.train", "agents.evaluate", "hemp_env.analysis",
                                    "hemp_env.analysis.paper"])
def test_commands_run_from_the_wheel(unpacked, module):
    out = run_from_wheel(unpacked, f"import runpy, sys; sys.argv = ['{module}', '--help']; "
                                   f"runpy.run_module('{module}', run_name='__main__')")
    assert "usage:" in out
