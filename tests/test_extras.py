"""The optional extras of pyproject.toml: every third-party import of every module is declared by
the project's dependencies or by the extra the module belongs to (read from the sources), and
each extra installs and runs alone in a fresh virtual environment (slow)."""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
EXTRA_MODULES = {
    "jax": ("hemp_env.wrappers.gymnax_env", "agents.jaxrl", "agents.training.jax_ppo_experiment",
            "agents.training.apg_experiment", "agents.evaluation.foresight", "agents.oracle",
            "agents.tune_lqi", "agents.tuning"),
    "train": ("hemp_env.wrappers.sb3_vec", "agents.sb3", "agents.training.sb3_experiment"),
    "tune": ("agents.tune",),
    "export": ("agents.deployment", "agents.export"),
    "dev": ("agents.control.qp_check",),
}
"""Extra -> the modules (and packages) that need it; every other module runs on the project's
own dependencies (`dev`: the MPC's exact-QP check, for the tests and benchmarks)."""
ALSO_NEEDS = {"export": ("train",), "tune": ("jax",)}
"""What a module of an extra may also import lazily, for the agents of another extra: exporting
an SB3 agent loads it with torch (the train extra); the tuner is the JAX PPO's."""
DISTRIBUTION_OF = {"PIL": "pillow", "yaml": "pyyaml", "stable_baselines3": "stable-baselines3"}
"""Import name -> distribution name, where they differ."""


def _name(requirement: str) -> str:
    return re.split(r"[<>=!~\[; ]", requirement, maxsplit=1)[0].strip().lower().replace("_", "-")


def _declared(extra: str | None) -> set[str]:
    names = {_name(r) for r in PYPROJECT["project"]["dependencies"]}
    extras = PYPROJECT["project"]["optional-dependencies"]
    pending = [] if extra is None else [extra, *ALSO_NEEDS.get(extra, ())]
    while pending:
        for requirement in extras[pending.pop()]:
            name = _name(requirement)
            if name == "hemp-env":  # an extra that takes another: hemp_env[jax]
                pending.extend(re.findall(r"\[(.*)\]", requirement)[0].split(","))
            else:
                names.add(name)
    return names


def _extra_of(module: str) -> str | None:
    for extra, modules in EXTRA_MODULES.items():
        if any(module == m or module.startswith(m + ".") for m in modules):
            return extra
    return None


def _third_party_imports(path: Path) -> set[str]:
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                 [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0
                 and node.module else [])
        for name in names:
            top = name.split(".")[0]
            if top not in sys.stdlib_module_names and top not in (
                    "hemp_env", "agents", "__future__"):
                found.add(DISTRIBUTION_OF.get(top, top).lower().replace("_", "-"))
    return found


def test_every_third_party_import_is_declared_by_its_extra():
    missing = {}
    for package in ("hemp_env", "agents"):
        for path in (ROOT / package).rglob("*.py"):
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            undeclared = _third_party_imports(path) - _declared(_extra_of(module))
            if undeclared:
                missing[module] = sorted(undeclared)
    assert not missing, missing


def test_every_module_of_the_extras_exists():
    for modules in EXTRA_MODULES.values():
        for module in modules:
            path = ROOT / Path(*module.split("."))
            assert path.is_dir() or path.with_suffix(".py").is_file(), module


# ------------------------------------------------------------------ each extra alone (slow)
JAX_TINY = ["--backend", "jax", "--n-envs", "4", "--total-timesteps", "256",
            "--episode-steps", "40", "--eval-freq", "0", "--final-eval-episodes", "2",
            "--baselines", "fixed:0", "--no-progress-bar"]
SB3_TINY = ["--algo", "ppo", "--n-envs", "4", "--hyperparams", "n_steps=64", "batch_size=128",
            "n_epochs=1", "--total-timesteps", "256", "--episode-steps", "40", "--eval-freq",
            "0", "--final-eval-episodes", "2", "--baselines", "fixed:0", "--no-progress-bar"]


def _fresh_venv(tmp_path: Path, *requirements: str) -> Path:
    """A new venv holding `requirements` (pip; torch, where asked, pinned to the CPU build
    first as scripts/setup.sh does); its python."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    python = venv / "bin" / "python"
    for group in requirements:
        subprocess.run([str(python), "-m", "pip", "install", "--quiet", *group.split()],
                       check=True, cwd=ROOT, timeout=1800)
    return python


def _run(python: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTHON", "VIRTUAL_ENV"))}
    return subprocess.run([str(python), *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=1800)


def _installed(python: Path, name: str, cwd: Path) -> bool:
    code = f"import importlib.util as u; print(u.find_spec({name!r}) is not None)"
    return _run(python, "-c", code, cwd=cwd).stdout.strip() == "True"


@pytest.mark.slow
def test_jax_extra_alone_trains_ppo_and_apg(tmp_path):
    python = _fresh_venv(tmp_path, f"{ROOT}[jax]")
    assert not _installed(python, "torch", tmp_path)
    for algo in ("ppo", "apg"):
        out = tmp_path / f"run_{algo}"
        result = _run(python, str(ROOT / "train.py"), "--algo", algo, *JAX_TINY, "--out",
                      str(out), cwd=tmp_path)
        assert result.returncode == 0, result.stderr[-3000:]
        assert (out / "report" / "report.md").is_file()


@pytest.mark.slow
def test_train_extra_alone_trains_sb3(tmp_path):
    python = _fresh_venv(tmp_path, "torch==2.13.0", f"{ROOT}[train]")
    assert not _installed(python, "optax", tmp_path)
    out = tmp_path / "run"
    result = _run(python, str(ROOT / "train.py"), *SB3_TINY, "--out", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert (out / "model.zip").is_file()


@pytest.mark.slow
def test_export_extra_alone_exports_a_shipped_agent(tmp_path):
    python = _fresh_venv(tmp_path, f"{ROOT}[export]")
    out = tmp_path / "apg_field.onnx"
    result = _run(python, "-m", "agents.export", "apg_field", "--out", str(out), cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    assert out.stat().st_size > 1000


@pytest.mark.slow
def test_tune_extra_alone_runs_a_study(tmp_path):
    python = _fresh_venv(tmp_path, f"{ROOT}[tune]")
    result = _run(python, "-m", "agents.tune", "--trials", "1", "--steps", "512", "--n-envs", "4",
                  "--evals", "1", "--out", str(tmp_path / "study"),
                  "--episodes", "2", "--storage", str(tmp_path / "journal.log"), cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
