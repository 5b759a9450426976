"""Host boundary of the jitted core: pytrees as one flat array, step results as one array.

Each leaf passed to or returned from a jitted call costs dispatch time, and each device-to-host
transfer costs more. The Gymnasium and SB3 front ends therefore hand the core a flat state and
flat params (`FlatLayout`) and receive one float32 array per step (`StepLayout`), which they
unpack into numpy observation, reward, flags and info on the host.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.envs.core import INFO_KEYS, TERMINATION_CAUSES
from hemp_env.envs.rewards import TERM_NAMES


class FlatLayout(NamedTuple):
    """Structure of a pytree stored as one float vector (hashable: usable as a static arg)."""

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

    def host_unflatten(self, flat: np.ndarray) -> Any:
        """`unflatten` on the host: numpy leaves (for rendering and inspection)."""
        leaves, start = [], 0
        for shape, dtype in zip(self.shapes, self.dtypes, strict=True):
            size = math.prod(shape)
            leaves.append(np.asarray(flat[start:start + size]).reshape(shape).astype(dtype))
            start += size
        return jax.tree_util.tree_unflatten(self.treedef, leaves)

    def flatten(self, tree: Any) -> jax.Array:
        """The leaves of `tree` (same structure) concatenated as a float vector."""
        dtype = jnp.result_type(float)
        leaves = jax.tree_util.tree_leaves(tree)
        if not any(isinstance(x, jax.core.Tracer) for x in leaves):
            # concrete values: assemble on the host, one transfer
            return jnp.asarray(np.concatenate([np.ravel(np.asarray(x)).astype(dtype)
                                               for x in leaves]))
        return jnp.concatenate([jnp.ravel(x).astype(dtype) for x in leaves])

    def unflatten(self, flat: jax.Array) -> Any:
        """Inverse of `flatten` (integer leaves are restored exactly up to 2**24)."""
        leaves, start = [], 0
        for shape, dtype in zip(self.shapes, self.dtypes, strict=True):
            size = math.prod(shape)
            leaves.append(jnp.reshape(flat[start:start + size], shape).astype(dtype))
            start += size
        return jax.tree_util.tree_unflatten(self.treedef, leaves)


_SCALARS = ("reward", "terminated", "truncated", "termination", *INFO_KEYS,
            *(f"reward_{t}" for t in (*TERM_NAMES, "termination")))


class StepLayout(NamedTuple):
    """Slices of the packed per-step float32 array (last axis) for an observation of size d."""

    obs_size: int

    @property
    def scalars(self) -> tuple[str, ...]:
        return _SCALARS

    @property
    def size(self) -> int:
        return 2 * self.obs_size + len(self.scalars)

    def pack(self, obs: jax.Array, final_obs: jax.Array, reward: jax.Array,
             terminated: jax.Array, truncated: jax.Array, info: dict[str, Any]) -> jax.Array:
        """One float32 vector: obs, final obs, the scalars."""
        terms = info["reward_terms"]
        scalars = [reward, terminated, truncated, info["termination"],
                   *(info[k] for k in INFO_KEYS),
                   *(terms[t] for t in (*TERM_NAMES, "termination"))]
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


_INFO_INDEX = [(key, _SCALARS.index(key)) for key in INFO_KEYS]
_TERM_INDEX = [(t, _SCALARS.index(f"reward_{t}")) for t in (*TERM_NAMES, "termination")]


def info_dict(scalars: list[float]) -> dict[str, Any]:
    """Gymnasium info of one env from its packed scalars (a list in `StepLayout.scalars`
    order): Python floats, the termination name and code, and the reward terms."""
    code = int(scalars[3])
    info: dict[str, Any] = {"termination": TERMINATION_CAUSES[code], "termination_code": code}
    for key, i in _INFO_INDEX:
        info[key] = scalars[i]
    info["reward_terms"] = {t: scalars[i] for t, i in _TERM_INDEX}
    return info
