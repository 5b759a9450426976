"""The docs run as written: every Python block of docs/*.md executes in a fresh interpreter
(slow: about 5 min in all), and every command line of their bash blocks parses with its
command's own parser."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from test_readme import parse_command

ROOT = Path(__file__).resolve().parents[1]
PAGES = sorted((ROOT / "docs").glob("*.md"))


def _blocks(page: Path, language: str) -> list[str]:
    return [code for lang, code in re.findall(r"```(\w+)\n(.*?)```", page.read_text(),
                                              flags=re.S) if lang == language]


PYTHON = [(page.name, i) for page in PAGES for i, _ in enumerate(_blocks(page, "python"))]
PREPARE = {
    # the page's own sweep command, on a 3 x 3 grid instead of 50 x 50: its .npz is the input
    ("analysis.md", 0): ["-m", "hemp_env.analysis", "sweep", "--x", "harvester_axle:2.4:3.6:3",
                         "--y", "trailer_axle:2.4:4.0:3", "--metrics",
                         "decay_rate,settling_distance[header],settling_distance[trailer]",
                         "--quiet"],
}
"""Commands of a page that a block reads the output of, run first with small settings."""


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=900, check=False,
                          env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin",
                               "XLA_FLAGS": os.environ["XLA_FLAGS"], "HEMP_ENV_WATCHDOG_S": "0"})


def test_every_page_block_is_collected():
    assert len(PYTHON) >= 15
    assert all(key in PYTHON for key in PREPARE)


@pytest.mark.slow
@pytest.mark.parametrize("page, index", PYTHON, ids=[f"{p}-{i}" for p, i in PYTHON])
def test_python_blocks_run_as_written(page, index, tmp_path):
    if (page, index) in PREPARE:
        prepared = _run(PREPARE[page, index], tmp_path)
        assert prepared.returncode == 0, prepared.stderr[-3000:]
    result = _run(["-c", _blocks(ROOT / "docs" / page, "python")[index]], tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]


@pytest.mark.parametrize("page", [p for p in PAGES if _blocks(p, "bash")],
                         ids=lambda p: p.name)
def test_command_lines_parse(page):
    lines = [line for code in _blocks(page, "bash") for line in
             code.replace("\\\n", " ").splitlines()]
    commands = [line.split("  #")[0].strip() for line in lines
                if "python" in line and not line.lstrip().startswith("#")
                and "-m timeit" not in line]  # timeit: the standard library's
    for command in commands:
        if command.endswith("--help"):
            with pytest.raises(SystemExit, match="0"):
                parse_command(command)
        else:
            parse_command(command)


def _anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation but - and _ dropped,
    spaces as -."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def _prose(page: Path) -> str:
    return re.sub(r"```.*?```", "", page.read_text(), flags=re.S)


def test_links_resolve():
    """Every relative link of README.md, docs/*.md and CHANGELOG.md names a file that exists
    and, with #anchor, a heading of that page."""
    pages = [ROOT / "README.md", *PAGES, ROOT / "CHANGELOG.md"]
    anchors = {page: {_anchor(h) for h in re.findall(r"^#+ (.*)$", _prose(page), flags=re.M)}
               for page in pages}
    broken = []
    for page in pages:
        for target in re.findall(r"\]\(([^)\s]+)\)", _prose(page)):
            if target.startswith(("http://", "https://", "mailto:")):
                continue
            path, _, anchor = target.partition("#")
            dest = (page.parent / path).resolve() if path else page
            if not dest.exists():
                broken.append(f"{page.name}: {target} (no such file)")
            elif anchor and dest.suffix == ".md" and anchor not in anchors.get(
                    dest, {_anchor(h) for h in re.findall(r"^#+ (.*)$", _prose(dest),
                                                           flags=re.M)}):
                broken.append(f"{page.name}: {target} (no such heading)")
    assert not broken, broken
