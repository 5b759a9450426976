"""Field plans kept on disk, so that a field planned once is read back by the next process.

Planning a field takes seconds to half a minute (the turn search and its swept-path checks);
`field.params.plan_for` keeps each plan in the process and, through this module, in a folder:
`$HEMP_ENV_PLAN_CACHE`, default `$XDG_CACHE_HOME/hemp_env/plans` (`~/.cache/hemp_env/plans`).
`HEMP_ENV_PLAN_CACHE=off` (or `0`, `false`, `no`, `none`) plans in every process.

A plan's file is named by the digest of its key (field, machine, plan options) together with
the package's source code and the versions of numpy and scipy, so a changed planner, or any
change of the package, plans anew. A file that cannot be read is planned anew and written
again; a file is written to a temporary name and renamed, so parallel processes can share the
folder. The folder is held under `MAX_BYTES`: after a write, the files read or written
longest ago are removed. The files are pickles: point the variable only at a folder of your own.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import os
import pickle
import tempfile
from pathlib import Path
from typing import Any

PLAN_CACHE_VARIABLE = "HEMP_ENV_PLAN_CACHE"
OFF_WORDS = ("off", "0", "false", "no", "none")
MAX_BYTES = 512 * 1024**2
"""Size the folder is held under (bytes; a plan is about 8 MB)."""
PACKAGE_ROOT = Path(__file__).resolve().parents[2]
"""The `hemp_env` package folder, whose sources key the cache."""


def plan_cache_dir() -> Path | None:
    """The cache folder (module docstring), or None where `HEMP_ENV_PLAN_CACHE` turns it off."""
    value = os.environ.get(PLAN_CACHE_VARIABLE)
    if value is not None:
        if value.strip().lower() in OFF_WORDS:
            return None
        return Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "hemp_env" / "plans"


@functools.cache
def code_digest() -> str:
    """sha1 of the package's Python sources and of numpy's and scipy's versions."""
    h = hashlib.sha1()
    for path in sorted(PACKAGE_ROOT.rglob("*.py")):
        h.update(str(path.relative_to(PACKAGE_ROOT)).encode())
        h.update(path.read_bytes())
    for name in ("numpy", "scipy"):
        try:
            h.update(f"{name}=={importlib.metadata.version(name)}".encode())
        except importlib.metadata.PackageNotFoundError:
            h.update(f"{name} absent".encode())
    return h.hexdigest()


def plan_path(key: tuple) -> Path | None:
    """The file of the plan of `key` (a tuple of strings), None with the cache off."""
    folder = plan_cache_dir()
    if folder is None:
        return None
    name = hashlib.sha1(repr((key, code_digest())).encode()).hexdigest()
    return folder / f"{name}.pkl"


def load_plan(key: tuple) -> Any | None:
    """The stored plan of `key`, or None (cache off, no file, or a file that cannot be read)."""
    path = plan_path(key)
    if path is None or not path.is_file():
        return None
    try:
        with path.open("rb") as file:
            stored_key, plan = pickle.load(file)
        os.utime(path)  # read now: kept longest
    except Exception:  # noqa: BLE001 - a truncated or foreign file: planned anew
        return None
    return plan if stored_key == key else None


def evict(folder: Path, max_bytes: int = MAX_BYTES) -> None:
    """Remove the plans of `folder` read or written longest ago until it holds <= `max_bytes`."""
    files = []
    for path in folder.glob("*.pkl"):
        try:
            stat = path.stat()
        except OSError:  # removed by another process meanwhile
            continue
        files.append((stat.st_mtime, stat.st_size, path))
    total = sum(size for _, size, _ in files)
    for _, size, path in sorted(files):
        if total <= max_bytes:
            break
        path.unlink(missing_ok=True)
        total -= size


def store_plan(key: tuple, plan: Any) -> Path | None:
    """Write `plan` for `key` (atomically); the file, or None with the cache off or where the
    folder cannot be written (the plan is then only kept in the process)."""
    path = plan_path(key)
    if path is None:
        return None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix=".tmp", delete=False) as file:
            pickle.dump((key, plan), file, protocol=pickle.HIGHEST_PROTOCOL)
        os.replace(file.name, path)
        evict(path.parent)
    except OSError:
        return None
    return path
