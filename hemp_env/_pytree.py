"""Small helpers for the frozen-dataclass pytrees of the package (params and state).

Validation policy: parameter pytrees check their values where users build them (`default`,
`from_dict`, `load`, `replace`, `make_env_params`), never in `__init__`/`__post_init__`: JAX
rebuilds pytrees through the constructor with tracers, cotangents, `None` or the ints of an
`in_axes` tree, and those must pass unchecked.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env._names import suggestion

T = TypeVar("T")


def pytree_dataclass(meta: tuple[str, ...] = ()) -> Callable[[type[T]], type[T]]:
    """Decorator: a frozen dataclass registered as a JAX pytree; `meta` fields are static."""

    def wrap(cls: type[T]) -> type[T]:
        cls = dataclasses.dataclass(frozen=True)(cls)
        names = [f.name for f in dataclasses.fields(cls)]
        unknown = set(meta) - set(names)
        if unknown:
            raise TypeError(f"meta fields {sorted(unknown)} are not fields of {cls.__name__}")
        jax.tree_util.register_dataclass(
            cls, data_fields=[n for n in names if n not in meta], meta_fields=list(meta))
        return cls

    return wrap


def is_concrete_tree(tree: Any) -> bool:
    """True when every leaf is a concrete numeric numpy/JAX array (no tracers, no placeholders).

    JAX rebuilds pytrees with other leaves (tracers, `None`, ints for `in_axes`); validation
    only makes sense for real values, so callers skip it otherwise.
    """
    leaves = jax.tree_util.tree_leaves(tree)
    for leaf in leaves:
        if isinstance(leaf, jax.core.Tracer) or not isinstance(leaf, (np.ndarray, jax.Array)):
            return False
        if not np.issubdtype(leaf.dtype, np.number):
            return False
    return bool(leaves)


def float_array(name: str, value: Any) -> jax.Array:
    """`value` as an array of JAX's default float dtype; `ValueError` naming `name` otherwise."""
    if isinstance(value, jax.core.Tracer):
        return value
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"'{name}' must be numeric, got {value!r}") from err
    return jnp.asarray(array, dtype=jnp.result_type(float))


def validated(obj: T) -> T:
    """`obj` after `obj.validate()` when all its leaves are concrete (skipped for tracers)."""
    if is_concrete_tree(obj):
        obj.validate()  # type: ignore[attr-defined]
    return obj


def replace_checked(obj: T, changes: Mapping[str, Any], convert: Callable[[str, Any], Any]) -> T:
    """`dataclasses.replace` with converted values, then `validated`; a clear `ValueError`
    listing the valid names for unknown keys."""
    names = [f.name for f in dataclasses.fields(obj)]
    unknown = sorted(set(changes) - set(names))
    if unknown:
        raise ValueError(f"unknown {type(obj).__name__} field {unknown[0]!r}"
                         f"{suggestion(unknown[0], names)}; valid names: {names}")
    return validated(dataclasses.replace(obj, **{k: convert(k, v) for k, v in changes.items()}))
