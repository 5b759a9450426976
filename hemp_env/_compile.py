"""XLA compile options of the package's jitted functions, and `jit`, which applies them.

XLA's CPU backend emits each fused loop either through its MLIR fusion emitters (the default
since they were added) or through its older LLVM IR loop emitters
(`xla_cpu_use_fusion_emitters=False`). The environment's programs consist of many small
fusions (several hundred per step), where the fusion emitters spend most of the compile time:
the single env's step compiled 2.5x faster with the IR emitters (7.9 against 19.6 s on a loaded
2-core CPU) and ran as fast (0.96x the time per call, 21 rounds); the batched autoreset step at
1024 envs compiled 1.6x faster at 0.98x its throughput; results agree to float rounding
(docs/results.md#jax-settings). The cold start `make + reset + step` went from 23 to 14 s on
that machine.

The option is probed once, by compiling a trivial function, the first time a `jit` of this
module is called (so importing the package still creates no JAX backend). A JAX whose XLA does
not know it compiles with its defaults; `HEMP_ENV_FUSION_EMITTERS=1` (a boolean word) keeps
XLA's default emitters.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp

FUSION_EMITTERS_VARIABLE = "HEMP_ENV_FUSION_EMITTERS"
IR_EMITTERS = {"xla_cpu_use_fusion_emitters": False}
"""The compile options this module prefers (module docstring)."""
_TRUE = ("1", "true", "yes", "on", "y", "t")
_FALSE = ("0", "false", "no", "off", "n", "f")


def fusion_emitters_wanted() -> bool:
    """Whether `HEMP_ENV_FUSION_EMITTERS` asks for XLA's default fusion emitters (default
    no); `ValueError` for a value that is not a boolean word."""
    value = os.environ.get(FUSION_EMITTERS_VARIABLE, "0").strip().lower()
    if value not in _TRUE + _FALSE:
        raise ValueError(f"{FUSION_EMITTERS_VARIABLE}={value!r}: expected one of "
                         f"{list(_TRUE + _FALSE)}")
    return value in _TRUE


@functools.cache
def compiler_options() -> dict[str, Any]:
    """`IR_EMITTERS` if this XLA accepts them and they are wanted, else {} (probed once)."""
    if fusion_emitters_wanted():
        return {}
    probe = jax.jit(lambda x: x + 1).lower(jax.ShapeDtypeStruct((), jnp.float32))
    try:
        probe.compile(compiler_options=IR_EMITTERS)
    except Exception:  # noqa: BLE001 - an XLA without the option: its defaults
        return {}
    return dict(IR_EMITTERS)


class _Jit:
    """`jax.jit(fun, compiler_options=compiler_options(), **options)`, created at first use
    (call, `lower`, `trace`, ...; every attribute of the jitted function is forwarded).

    Called inside another transformation (a caller's `jit`, `vmap`, `grad`, `scan`), where JAX
    accepts compile options only on the outermost `jit`, it is the plain `jax.jit(fun,
    **options)`: the caller's compile then applies."""

    def __init__(self, fun: Callable[..., Any], options: dict[str, Any]) -> None:
        functools.update_wrapper(self, fun)
        self._fun, self._options = fun, options
        self._jitted: Any = None
        self._nested: Any = None

    def _get(self) -> Any:
        if self._jitted is None:
            self._jitted = jax.jit(self._fun, compiler_options=compiler_options(),
                                   **self._options)
        return self._jitted

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        try:
            return self._get()(*args, **kwargs)
        except ValueError as err:  # JAX refuses compile options on a nested jit
            if "compiler_options" not in str(err):
                raise
        if self._nested is None:
            self._nested = jax.jit(self._fun, **self._options)
        return self._nested(*args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        return getattr(self._get(), name)


def jit(fun: Callable[..., Any] | None = None, **options: Any) -> Any:
    """`jax.jit` with the package's `compiler_options`; as a decorator, with or without
    `jax.jit`'s keyword options (`@jit`, `@jit(static_argnames=...)`)."""
    if fun is None:
        return functools.partial(jit, **options)
    return _Jit(fun, options)
