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
           "hemp-matrix": "agents.matrix:main", "hemp-export": "agents.export:main",
           "hemp-tune": "agents.tune:main", "hemp-tune-baselines": "agents.tune_baselines:main",
           "hemp-tune-lqi": "agents.tune_lqi:main",
           "hemp-oracle": "agents.oracle:main", "hemp-analysis": "hemp_env.analysis.cli:main",
           "hemp-paper": "hemp_env.analysis.paper:main"}


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built from a copy of the sources (setuptools writes build/ next to them)."""
    source = tmp_path_factory.mktemp("source")
    for name in ("hemp_env", "agents"):
        shutil.copytree(ROOT / name, source / name, ignore=shutil.ignore_patterns("__pycache__"))
    for name in ("pyproject.toml", "README.md", "LICENSE"):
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
                                                          "apg_curved", "apg_whole_field")
             for name in ("model.npz", "config.json", "env_params.json")}
    data |= {f"agents/pretrained/ppo_field/{name}" for name in (
        "model.zip", "best_model.zip", "vecnormalize.pkl", "config.json", "env_params.json",
        "hyperparams.yml", "report/report.md")}
    data |= {f"agents/aggregates/{p.name}" for p in (ROOT / "agents/aggregates").glob("*.toml")}
    data |= {f"hemp_env/envs/data/rows/{name}" for name in ("field_row_3.csv",
                                                            "field_row_7.geojson")}
    assert len(data) > 20 and data <= names, sorted(data - names)
    shipped = {str(p.relative_to(ROOT)) for package in ("hemp_env", "agents")
               for p in (ROOT / package).rglob("*") if p.is_file() and "__pycache__" not in
               p.parts and p.suffix not in (".py", ".pyc")}
    assert shipped <= names, sorted(shipped - names)  # every data file of both packages
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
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
print(load_hyperparams("ppo", "HempHarvesterStraight-v2")["n_envs"])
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


@pytest.mark.slow
def test_fresh_venv_evaluates_a_shipped_agent_and_an_aggregate_task(wheel, tmp_path):
    """The wheel installed into a fresh venv (the dependencies from this interpreter's
    site-packages, nothing downloaded), its commands run from a folder outside the checkout."""
    import site
    import sysconfig

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    python = venv / "bin" / "python"
    purelib = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig."
                              "get_paths()['purelib'])"], check=True, capture_output=True,
                             text=True).stdout.strip()
    parents = [*site.getsitepackages(), sysconfig.get_paths()["purelib"]]
    Path(purelib, "dependencies.pth").write_text("\n".join(dict.fromkeys(parents)) + "\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    subprocess.run([str(python), "-m", "pip", "install", "--no-deps", "--no-index",
                    "--ignore-installed", "--quiet", str(wheel)], check=True, env=env,
                   capture_output=True)
    work = tmp_path / "elsewhere"
    work.mkdir()

    def command(*args: str) -> str:
        result = subprocess.run([str(venv / "bin" / args[0]), *args[1:]], cwd=work, env=env,
                                capture_output=True, text=True, check=False, timeout=900)
        assert result.returncode == 0, result.stderr[-3000:]
        return result.stdout

    where = subprocess.run([str(python), "-c", "import agents, hemp_env; print(agents.__file__,"
                            " hemp_env.__file__)"], cwd=work, env=env, capture_output=True,
                           text=True, check=True).stdout.split()
    assert all(Path(w).is_relative_to(Path(purelib)) for w in where), where
    out = command("hemp-evaluate", "apg_field", "lqi", "--episodes", "2", "--out", "eval",
                  "--no-progress")
    assert "apg_field" in out and (work / "eval" / "report.md").is_file()
    command("hemp-matrix", "lqi", "--tasks", "straight_field_loaded_trailer", "--episodes", "2",
            "--out", "matrix", "--no-progress")
    assert "straight_field_loaded_trailer" in (work / "matrix" / "matrix.md").read_text()
