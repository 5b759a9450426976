"""hemp_env's choice of JAX CPU dispatch, checked in fresh interpreters."""

import os
import subprocess
import sys

import pytest

from hemp_env._jax_setup import (
    ASYNC_DISPATCH_VARIABLE,
    EIGEN_FLAG,
    EIGEN_OPT_OUT_VARIABLE,
    with_eigen_protection,
)

REPORT = """
import sys
import jax
if "--init-first" in sys.argv:
    jax.numpy.zeros(1).block_until_ready()  # the CPU backend exists before hemp_env is imported
import hemp_env
print(jax.config.read("jax_cpu_enable_async_dispatch"))
"""


def _async_dispatch(*args: str, variable: str | None = None) -> bool:
    env = {k: v for k, v in os.environ.items() if k != ASYNC_DISPATCH_VARIABLE}
    if variable is not None:
        env[ASYNC_DISPATCH_VARIABLE] = variable
    result = subprocess.run([sys.executable, "-c", REPORT, *args], capture_output=True,
                            text=True, env=env, check=True, timeout=120)
    return result.stdout.strip().splitlines()[-1] == "True"


@pytest.mark.parametrize(("args", "variable", "expected"), [
    ((), None, False),                # hemp_env chooses synchronous dispatch
    ((), "1", True),                  # the user's choice wins
    ((), "false", False),
    (("--init-first",), None, True),  # an existing backend is left as it is
])
def test_cpu_dispatch_choice(args, variable, expected):
    assert _async_dispatch(*args, variable=variable) is expected


def test_bad_variable_value_is_an_error():
    env = {**os.environ, ASYNC_DISPATCH_VARIABLE: "maybe"}
    result = subprocess.run([sys.executable, "-c", "import hemp_env"], capture_output=True,
                            text=True, env=env, timeout=120)
    assert result.returncode != 0 and ASYNC_DISPATCH_VARIABLE in result.stderr


FLAGS_REPORT = """
import os, sys
import jax
if "--init-first" in sys.argv:
    jax.numpy.zeros(1).block_until_ready()
import hemp_env
print(repr(os.environ.get("XLA_FLAGS", "")))
"""


def _xla_flags(*args: str, **variables: str) -> str:
    env = {k: v for k, v in os.environ.items()
           if k not in ("XLA_FLAGS", EIGEN_OPT_OUT_VARIABLE)}
    env.update(variables)
    result = subprocess.run([sys.executable, "-c", FLAGS_REPORT, *args], capture_output=True,
                            text=True, env=env, check=True, timeout=120)
    return eval(result.stdout.strip().splitlines()[-1])  # noqa: S307 (repr of a str)


@pytest.mark.parametrize(("args", "variables", "expected"), [
    ((), {}, EIGEN_FLAG),                                         # protected by default
    ((), {"XLA_FLAGS": "--xla_cpu_use_fusion_emitters=false"},   # the user's flags kept
     f"--xla_cpu_use_fusion_emitters=false {EIGEN_FLAG}"),
    ((), {"XLA_FLAGS": "--xla_cpu_multi_thread_eigen=true"},     # the user's own choice wins
     "--xla_cpu_multi_thread_eigen=true"),
    ((), {EIGEN_OPT_OUT_VARIABLE: "1"}, ""),                      # the documented opt-out
    (("--init-first",), {}, ""),                                  # too late: left as it is
])
def test_eigen_pool_protection(args, variables, expected):
    assert _xla_flags(*args, **variables) == expected


def test_protected_process_computes():
    """XLA accepts the flag (an unknown XLA flag aborts the process) and jitted code runs."""
    code = ("import hemp_env, jax.numpy as jnp; "
            "print(float((jnp.ones((64, 64)) @ jnp.ones(64)).sum()))")
    env = {k: v for k, v in os.environ.items() if k != EIGEN_OPT_OUT_VARIABLE}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                            env=env, check=True, timeout=120)
    assert result.stdout.strip() == "4096.0"


def test_with_eigen_protection_is_idempotent():
    once = with_eigen_protection("--a=1")
    assert once == f"--a=1 {EIGEN_FLAG}" and with_eigen_protection(once) == once
