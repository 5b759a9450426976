"""The package's XLA compile options (`hemp_env._compile`): what they choose, and that a
function compiled with them computes what XLA's defaults compute."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import hemp_env
from hemp_env import _compile
from hemp_env.physics.dynamics import state_derivative, with_tyre_states


def test_the_ir_emitters_are_chosen_unless_the_variable_asks_for_the_default(monkeypatch):
    monkeypatch.delenv(_compile.FUSION_EMITTERS_VARIABLE, raising=False)
    assert _compile.compiler_options() == _compile.IR_EMITTERS  # this JAX knows the option
    _compile.compiler_options.cache_clear()
    try:
        monkeypatch.setenv(_compile.FUSION_EMITTERS_VARIABLE, "1")
        assert _compile.compiler_options() == {}
        monkeypatch.setenv(_compile.FUSION_EMITTERS_VARIABLE, "maybe")
        with pytest.raises(ValueError, match=_compile.FUSION_EMITTERS_VARIABLE):
            _compile.fusion_emitters_wanted()
    finally:
        _compile.compiler_options.cache_clear()


def test_the_right_hand_side_agrees_with_xla_defaults():
    """float64: one right-hand side of a drawn state, compiled with the package's options and
    with XLA's defaults, agrees to round-off."""
    p = hemp_env.AggregateParams.default()
    conditions = hemp_env.FieldConditions.nominal()
    q, qd = hemp_env.straight_motion_state(1.54)
    state = with_tyre_states(p, jnp.concatenate([q, qd]), jnp.asarray(0.0))
    state = state + 0.05 * jax.random.normal(jax.random.key(3), state.shape)

    def rhs(x):
        return state_derivative(p, x, jnp.asarray(0.1), conditions)

    ours = _compile.jit(rhs)(state)
    # XLA's default emitters asked for by name: the test session's XLA_FLAGS (tests/conftest.py)
    # turn them off for every other compile
    default = jax.jit(rhs).lower(state).compile(
        compiler_options={"xla_cpu_use_fusion_emitters": True})(state)
    assert ours.dtype == jnp.float64
    np.testing.assert_allclose(ours, default, rtol=1e-12, atol=1e-12 * float(jnp.max(
        jnp.abs(default))))


def test_a_jit_of_the_package_works_inside_a_callers_transformations():
    """Compile options are only allowed on the outermost jit: inside a caller's jit, vmap
    and grad the package's jitted function is the plain one, with the same values."""
    fn = _compile.jit(lambda x, k: jnp.sin(x) * k, static_argnames="k")
    x = jnp.linspace(0.0, 1.0, 5)
    expected = np.sin(np.asarray(x)) * 2.0
    np.testing.assert_allclose(fn(x, k=2.0), expected, rtol=1e-12)
    np.testing.assert_allclose(jax.jit(lambda y: fn(y, k=2.0))(x), expected, rtol=1e-12)
    np.testing.assert_allclose(jax.vmap(lambda y: fn(y, k=2.0))(x), expected, rtol=1e-12)
    np.testing.assert_allclose(jax.grad(lambda y: fn(y, k=2.0))(0.3), 2.0 * np.cos(0.3),
                               rtol=1e-12)
