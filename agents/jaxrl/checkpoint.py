"""Saving and restoring JAX training states and policies as .npz files (no pickle).

A checkpoint holds every leaf of a training state (all seeds), each under its path in the
tree (`tree:params.pi.0.0`, `tree:obs_moments.mean`, ...), plus `meta_` entries such as
`num_timesteps`. Restoring needs a template of the same structure (the state a fresh `init`
gives, as shapes) and matches the leaves by path: a file whose paths, shapes or dtypes differ
from the template's is a `ValueError` naming the first mismatch, never silently reshaped or
assigned to another leaf of the same shape. Files written before the paths were stored
(`leaf_00000`... in tree order) are read by position, with the same checks.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import jax
import numpy as np

CHECKPOINT_PATTERN = re.compile(r"state_(\d+)_steps\.npz$")


TREE_PREFIX = "tree:"
"""Prefix of a leaf's entry: `tree:` + its path in the tree, parts joined by dots."""


def leaf_names(tree: Any) -> list[str]:
    """The entry names of `tree`'s leaves, in tree order (`TREE_PREFIX` + path)."""
    paths = [path for path, _ in jax.tree_util.tree_flatten_with_path(tree)[0]]
    return [TREE_PREFIX + jax.tree_util.keystr(p, simple=True, separator=".") for p in paths]


def save_tree(path: Path, tree: Any, **extra: Any) -> Path:
    """Write the leaves of `tree` (device arrays fetched) under their paths, and scalar
    `extra` entries."""
    tree = jax.device_get(tree)
    names = leaf_names(tree)
    if len(set(names)) != len(names):
        raise ValueError("two leaves of the tree share a path name; cannot save it by path")
    arrays = {name: np.asarray(leaf) for name, leaf in
              zip(names, jax.tree_util.tree_leaves(tree), strict=True)}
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
    expected, treedef = jax.tree_util.tree_flatten(template)
    wanted = leaf_names(template)
    with np.load(path) as data:
        stored = [k for k in data.files if k.startswith(TREE_PREFIX)]
        extra = {k[5:]: data[k].item() for k in data.files if k.startswith("meta_")}
        if stored:
            missing = [n for n in wanted if n not in stored]
            unknown = [n for n in stored if n not in wanted]
            if missing or unknown:
                raise ValueError(
                    f"{str(path)!r} holds {len(stored)} arrays, the run's state has "
                    f"{len(wanted)}; not in the file: {missing[:3]}, not in the state: "
                    f"{unknown[:3]}: saved by a different configuration")
            leaves, labels = [data[n] for n in wanted], wanted
        else:  # a file from before the paths were stored: its leaves in tree order
            positional = sorted(k for k in data.files if k.startswith("leaf_"))
            leaves = [data[k] for k in positional]
            labels = [f"array {i}" for i in range(len(leaves))]
    if len(leaves) != len(expected):
        raise ValueError(f"{str(path)!r} holds {len(leaves)} arrays, the run's state has "
                         f"{len(expected)}: saved by a different configuration")
    for label, leaf, want in zip(labels, leaves, expected, strict=True):
        if leaf.shape != tuple(want.shape) or leaf.dtype != np.dtype(want.dtype):
            raise ValueError(f"{str(path)!r}: {label} is {leaf.dtype}{list(leaf.shape)}, "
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
