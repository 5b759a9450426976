"""The flat host boundary: pytrees as chunks below XLA's sequential-execution buffer size."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from hemp_env.envs.common.env_params import make_env_params
from hemp_env.envs.straight import core
from hemp_env.wrappers.packing import SEQUENTIAL_BYTES, FlatLayout, chunk_length


def test_chunks_stay_below_the_sequential_buffer_size():
    assert chunk_length(np.float32) == 127 and chunk_length(np.float64) == 63
    for dtype in (np.float32, np.float64):
        assert chunk_length(dtype) * np.dtype(dtype).itemsize < SEQUENTIAL_BYTES


def test_env_state_round_trips_through_chunks_concrete_and_traced():
    """The env state (more than one chunk, leaves straddling chunk boundaries, an int32 step
    count) comes back exactly, flattened on the host and inside jit."""
    params = make_env_params("typical")
    _, state = core.reset(jax.random.key(3), params)
    state = state.replace(step_count=jnp.asarray(123, jnp.int32))
    layout = FlatLayout.of(state)
    chunks = layout.flatten(state)
    limit = chunk_length(jnp.result_type(float))
    assert len(chunks) > 1 and all(c.size <= limit for c in chunks)
    assert sum(c.size for c in chunks) == layout.size
    assert [c.shape for c in chunks] == [s.shape for s in layout.specs()]
    traced = jax.jit(lambda s: layout.flatten(s))(state)
    for a, b in zip(chunks, traced, strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    for back in (jax.jit(layout.unflatten)(chunks), layout.host_unflatten(chunks)):
        for a, b in zip(jax.tree_util.tree_leaves(state), jax.tree_util.tree_leaves(back),
                        strict=True):
            assert np.asarray(a).dtype == np.asarray(b).dtype
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
