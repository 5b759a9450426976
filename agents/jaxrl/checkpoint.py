"""Saving and restoring JAX training states and policies as .npz files (no pickle).

A checkpoint holds every leaf of a `TrainState` (all seeds) in tree order, `leaf_00000`...,
plus `num_timesteps` and `update`. Restoring needs a template of the same structure (the
state a fresh `init` gives, as shapes): a file whose leaves differ in number, shape or dtype
is a `ValueError` naming the first mismatch, never silently reshaped.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import jax
import numpy as np

CHECKPOINT_PATTERN = re.compile(r"state_(\d+)_steps\.npz$")


def save_tree(path: Path, tree: Any, **extra: Any) -> Path:
    """Write the leaves of `tree` (device arrays fetched) and scalar `extra` entries."""
    leaves = jax.tree_util.tree_leaves(jax.device_get(tree))
    arrays = {f"leaf_{i:05d}": np.asarray(leaf) for i, leaf in enumerate(leaves)}
    arrays.update({f"meta_{k}": np.asarray(v) for k, v in extra.items()})
    return write_npz(path, arrays)


def write_npz(path: Path, arrays: dict[str, np.ndarray]) -> Path:
    """`np.savez` through a temporary file: the file is complete or absent."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez(tmp, **arrays)
    tmp.replace(path)
    return path


def load_tree(path: Path, template: Any) -> tuple[Any, dict[str, Any]]:
    """(tree with the structure of `template`, extra entries) from `save_tree`'s file."""
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} not found")
    with np.load(path) as data:
        names = sorted(k for k in data.files if k.startswith("leaf_"))
        leaves = [data[k] for k in names]
        extra = {k[5:]: data[k].item() for k in data.files if k.startswith("meta_")}
    expected, treedef = jax.tree_util.tree_flatten(template)
    if len(leaves) != len(expected):
        raise ValueError(f"{str(path)!r} holds {len(leaves)} arrays, the run's state has "
                         f"{len(expected)}: saved by a different configuration")
    for i, (leaf, want) in enumerate(zip(leaves, expected, strict=True)):
        if leaf.shape != tuple(want.shape) or leaf.dtype != np.dtype(want.dtype):
            raise ValueError(f"{str(path)!r}: array {i} is {leaf.dtype}{list(leaf.shape)}, "
                             f"the run's state needs {np.dtype(want.dtype)}"
                             f"{list(want.shape)}: saved by a different configuration")
    return jax.tree_util.tree_unflatten(treedef, leaves), extra


def checkpoint_path(folder: Path, num_timesteps: int) -> Path:
    return folder / f"state_{num_timesteps}_steps.npz"


def latest_state(folder: Path) -> tuple[Path, int] | None:
    """(newest checkpoint file, its step count) in `folder`, None if there is none."""
    if not folder.is_dir():
        return None
    found = [(int(m.group(1)), p) for p in folder.iterdir()
             if (m := CHECKPOINT_PATTERN.search(p.name))]
    if not found:
        return None
    steps, path = max(found)
    return path, steps
