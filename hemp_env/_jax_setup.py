"""Process-level JAX settings that hemp_env chooses for its users (documented in the README).

JAX's CPU client runs each computation that its cost model does not call cheap on a worker
thread ("async dispatch"). An environment step is a few tens of microseconds of work, and
handing it to another thread and waking the caller again costs more than that on small
machines (measured: single-env steps 3-4x slower on a 2-core VM, benchmarks/env_speed.py). So
importing hemp_env switches JAX to synchronous CPU dispatch, unless

- the environment variable `HEMP_ENV_ASYNC_DISPATCH` is set (a boolean such as 1/0 or
  true/false: true keeps JAX's asynchronous dispatch), or
- JAX's backends already exist (the setting is read when the CPU client is created; it then
  stays as it is).

A user who wants async dispatch can also call
`jax.config.update("jax_cpu_enable_async_dispatch", True)` after importing hemp_env and before
the first JAX computation. Results are identical either way; only the overlap of Python with
CPU computations goes.

No hang by default. XLA:CPU's multi-threaded Eigen pool can wedge a process in its first
jitted call, every thread parked and nothing printed (seen in a clean-clone test run on JAX
0.10.2, and reported for that JAX line on vmapped graphs, where switching the pool off
removed it). Importing hemp_env therefore appends `--xla_cpu_multi_thread_eigen=false` to the
process's `XLA_FLAGS` (`EIGEN_FLAG`), keeping every flag the user set, unless

- the user's `XLA_FLAGS` already name `xla_cpu_multi_thread_eigen` (their value is kept),
- the environment variable `HEMP_ENV_MULTI_THREAD_EIGEN` is true (the opt-out), or
- JAX's backends already exist (XLA reads its flags once, when the CPU client is created).

Subprocesses inherit the flag through the environment. Its cost is measured by
benchmarks/eigen_pool_cost.py (docs/results.md, JAX settings): the batched core runs at
1.09x the steps/s without the pool, a short training in 0.99x the time.
"""

from __future__ import annotations

import os

import jax

ASYNC_DISPATCH_VARIABLE = "HEMP_ENV_ASYNC_DISPATCH"
EIGEN_OPT_OUT_VARIABLE = "HEMP_ENV_MULTI_THREAD_EIGEN"
EIGEN_FLAG = "--xla_cpu_multi_thread_eigen=false"
_TRUE = ("1", "true", "yes", "on", "y", "t")
_FALSE = ("0", "false", "no", "off", "n", "f")


def _backends_exist() -> bool:
    from jax._src import xla_bridge

    check = getattr(xla_bridge, "backends_are_initialized", None)
    return bool(check()) if check is not None else bool(getattr(xla_bridge, "_backends", {}))


def _boolean_variable(name: str) -> bool:
    """The boolean word of environment variable `name` (default false); `ValueError` for a
    value that is not one."""
    value = os.environ.get(name, "0").strip().lower()
    if value not in _TRUE + _FALSE:
        raise ValueError(f"{name}={value!r}: expected one of {list(_TRUE + _FALSE)}")
    return value in _TRUE


def async_dispatch_wanted() -> bool:
    """Whether `HEMP_ENV_ASYNC_DISPATCH` asks for JAX's asynchronous CPU dispatch (default no);
    `ValueError` for a value that is not a boolean word."""
    return _boolean_variable(ASYNC_DISPATCH_VARIABLE)


def with_eigen_protection(xla_flags: str) -> str:
    """`xla_flags` (an `XLA_FLAGS` value) with `EIGEN_FLAG` appended, unless it already names
    `xla_cpu_multi_thread_eigen` (then unchanged)."""
    if "xla_cpu_multi_thread_eigen" in xla_flags:
        return xla_flags
    return " ".join([xla_flags.strip(), EIGEN_FLAG]).strip()


def protect_from_eigen_wedge() -> bool:
    """Switch XLA:CPU's multi-threaded Eigen pool off for this process and its children as
    described above; True when `XLA_FLAGS` now carries the protection (the user's own value
    for it included), False on the opt-out or when JAX's backends already exist."""
    if _boolean_variable(EIGEN_OPT_OUT_VARIABLE) or _backends_exist():
        return False
    os.environ["XLA_FLAGS"] = with_eigen_protection(os.environ.get("XLA_FLAGS", ""))
    return True


def prefer_synchronous_cpu_dispatch() -> bool:
    """Set JAX's CPU dispatch as described above; True when the setting was applied."""
    if _backends_exist():
        return False
    jax.config.update("jax_cpu_enable_async_dispatch", async_dispatch_wanted())
    return True
