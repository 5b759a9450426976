"""Host boundary of the jitted core: pytrees as one flat array, step results as one array.

Each leaf passed to or returned from a jitted call costs dispatch time, and each device-to-host
transfer costs more. The Gymnasium and SB3 front ends therefore hand the core a flat state and
flat params (`FlatLayout`) and receive one float32 array per step (`StepLayout`), which they
unpack into numpy observation, reward, flags and info on the host.

A flat pytree is a tuple of chunks, each below `SEQUENTIAL_BYTES`: XLA's CPU runtime runs a
program whose buffers are all smaller than that on the calling thread, and hands one with a
larger buffer to its thread pool, which costs about 100 us a step on a 2-core CPU (one 154-float
state vector made the single-env step take 120-250 us instead of 25 us; benchmarks/env_speed.py).
"""

from __future__ import annotations

import functools
import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.envs.straight.core import TERMINATION_CAUSES

SEQUENTIAL_BYTES = 512
"""Buffer size (bytes) from which XLA's CPU thunk executor runs a program on its thread pool."""


def chunk_length(dtype: Any) -> int:
    """Largest chunk (elements) of `dtype` that stays below `SEQUENTIAL_BYTES`."""
    return SEQUENTIAL_BYTES // np.dtype(dtype).itemsize - 1


class FlatLayout(NamedTuple):
    """Structure of a pytree stored as a tuple of float vectors, each below
    `SEQUENTIAL_BYTES` (hashable: usable as a static arg)."""

    treedef: Any
    shapes: tuple[tuple[int, ...], ...]
    dtypes: tuple[str, ...]

    @classmethod
    def of(cls, tree: Any) -> FlatLayout:
        """Layout of `tree` (arrays or `jax.ShapeDtypeStruct`s, e.g. from `jax.eval_shape`)."""
        leaves, treedef = jax.tree_util.tree_flatten(tree)
        return cls(treedef, tuple(tuple(x.shape) for x in leaves),
                   tuple(str(x.dtype) for x in leaves))

    @property
    def size(self) -> int:
        return sum(math.prod(s) for s in self.shapes)

    def _pieces(self, start: int, size: int, chunk: int) -> list[tuple[int, int, int]]:
        """(chunk index, offset, length) of the flat range [start, start + size)."""
        pieces = []
        while size > 0:
            index, offset = divmod(start, chunk)
            length = min(size, chunk - offset)
            pieces.append((index, offset, length))
            start, size = start + length, size - length
        return pieces

    def host_unflatten(self, flat: tuple[np.ndarray, ...]) -> Any:
        """`unflatten` on the host: numpy leaves (for rendering and inspection)."""
        flat = np.concatenate([np.ravel(np.asarray(c)) for c in flat])
        leaves, start = [], 0
        for shape, dtype in zip(self.shapes, self.dtypes, strict=True):
            size = math.prod(shape)
            leaves.append(flat[start:start + size].reshape(shape).astype(dtype))
            start += size
        return jax.tree_util.tree_unflatten(self.treedef, leaves)

    def flatten(self, tree: Any) -> tuple[jax.Array, ...]:
        """The leaves of `tree` (same structure) as float vectors of `chunk_length` elements
        (the last one shorter)."""
        dtype = jnp.result_type(float)
        chunk = chunk_length(dtype)
        leaves = jax.tree_util.tree_leaves(tree)
        if not any(isinstance(x, jax.core.Tracer) for x in leaves):
            # concrete values: assemble on the host, one transfer per chunk
            flat = np.concatenate([np.ravel(np.asarray(x)).astype(dtype) for x in leaves])
            return tuple(jnp.asarray(flat[k:k + chunk]) for k in range(0, flat.size, chunk))
        parts: list[list[jax.Array]] = [[] for _ in range(-(-self.size // chunk))]
        start = 0
        for x in leaves:
            values = jnp.ravel(x).astype(dtype)
            used = 0
            for index, _, length in self._pieces(start, values.size, chunk):
                parts[index].append(values[used:used + length])
                used += length
            start += values.size
        return tuple(jnp.concatenate(p) for p in parts)

    def unflatten(self, flat: tuple[jax.Array, ...]) -> Any:
        """Inverse of `flatten` (integer leaves are restored exactly up to 2**24)."""
        chunk = chunk_length(flat[0].dtype)
        leaves, start = [], 0
        for shape, dtype in zip(self.shapes, self.dtypes, strict=True):
            size = math.prod(shape)
            pieces = [flat[i][o:o + n] for i, o, n in self._pieces(start, size, chunk)]
            values = pieces[0] if len(pieces) == 1 else jnp.concatenate(pieces)
            leaves.append(jnp.reshape(values, shape).astype(dtype))
            start += size
        return jax.tree_util.tree_unflatten(self.treedef, leaves)

    def specs(self) -> tuple[jax.ShapeDtypeStruct, ...]:
        """Shapes of the chunks of `flatten` (for ahead-of-time compilation)."""
        dtype = jnp.result_type(float)
        chunk = chunk_length(dtype)
        return tuple(jax.ShapeDtypeStruct((min(chunk, self.size - k),), dtype)
                     for k in range(0, self.size, chunk))


@functools.cache
def _scalars(info_keys: tuple[str, ...], reward_terms: tuple[str, ...]) -> tuple[str, ...]:
    return ("reward", "terminated", "truncated", "termination", *info_keys,
            *(f"reward_{t}" for t in reward_terms))


class StepLayout(NamedTuple):
    """Slices of the packed per-step float32 array (last axis) for an observation of size d,
    the info scalars `info_keys` (the core's, e.g. `core.INFO_KEYS`) and the reward's terms
    `reward_terms` (`hemp_env.envs.common.rewards.term_names` of the env's reward)."""

    obs_size: int
    info_keys: tuple[str, ...]
    reward_terms: tuple[str, ...]

    @property
    def scalars(self) -> tuple[str, ...]:
        return _scalars(self.info_keys, self.reward_terms)

    @property
    def size(self) -> int:
        return 2 * self.obs_size + len(self.scalars)

    def pack(self, obs: jax.Array, final_obs: jax.Array, reward: jax.Array,
             terminated: jax.Array, truncated: jax.Array, info: dict[str, Any]) -> jax.Array:
        """One float32 vector: obs, final obs, the scalars."""
        terms = info["reward_terms"]
        scalars = [reward, terminated, truncated, info["termination"],
                   *(info[k] for k in self.info_keys),
                   *(terms[t] for t in self.reward_terms)]
        scalars = jnp.stack([jnp.asarray(x, jnp.float32) for x in scalars])
        return jnp.concatenate([obs.astype(jnp.float32), final_obs.astype(jnp.float32),
                                scalars])

    def unpack(self, packed: np.ndarray) -> dict[str, np.ndarray]:
        """Numpy views (last axis split): obs, final_obs and the scalars by name."""
        d = self.obs_size
        out = {"obs": packed[..., :d], "final_obs": packed[..., d:2 * d]}
        for i, name in enumerate(self.scalars):
            out[name] = packed[..., 2 * d + i]
        return out

    def info(self, scalars: list[float]) -> dict[str, Any]:
        """Gymnasium info of one env from its packed scalars (a list in `scalars` order):
        Python floats, the termination name and code, and the reward terms."""
        code = int(scalars[3])
        info: dict[str, Any] = {"termination": TERMINATION_CAUSES[code],
                                "termination_code": code}
        start = 4 + len(self.info_keys)
        info.update(zip(self.info_keys, scalars[4:start], strict=True))
        info["reward_terms"] = dict(zip(self.reward_terms, scalars[start:], strict=True))
        return info

