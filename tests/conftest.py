"""Test configuration: float64 everywhere so that accuracy assertions are meaningful, and one
persistent XLA compilation cache and one field plan cache for the session.

The default float32 path is checked separately in a subprocess (test_simulate_inputs.py).

The caches live in `TEST_CACHE` (`$HEMP_ENV_TEST_CACHE`, default `~/.cache/hemp_env/tests`, a
user cache like pip's, so a second checkout on the same machine shares it; an empty folder
measures a cold start): XLA's executables in `COMPILATION_CACHE` (its `jax` folder), the
planned fields in `PLAN_CACHE` (its `plans` folder, `hemp_env.envs.field.plan_cache`). Both are
shared by the parallel workers of pytest-xdist and by the `train.py` subprocesses of the
training tests (`training_runs.py`): a function that two workers, two runs or two sessions
compile is compiled once, a field they plan is planned once. The compilation cache's size
limit turns on JAX's file lock around every read and write, which makes it safe for several
processes, and evicts the least recently used entries. Executables are keyed by their program
and compile options, plans by the package's sources, so a changed function is compiled anew
and a changed planner plans anew.
"""

import os
from pathlib import Path

# XLA's older CPU loop emitters compile this project's many small fusions 1.4-2.5x faster at
# the same speed and results to rounding (hemp_env/_compile.py); the package applies them to
# the env's functions, the tests to every function they compile, train.py subprocesses included.
# The tests' programs are small cases run a few times, where LLVM's optimisation of the
# compiled code costs more than it saves: the session compiles at LLVM's lowest level without
# its expensive passes (`TEST_COMPILE_FLAGS`; the default suite from an empty cache took 412
# against 555 s on 2 cores, docs/results.md#the-test-suite). The package's own defaults are
# not changed. (Importing the package creates no JAX backend, so XLA_FLAGS set here apply.)
import jax  # noqa: E402

from hemp_env._compile import fusion_emitters_wanted  # noqa: E402

TEST_COMPILE_FLAGS = ("--xla_backend_optimization_level=0",
                      "--xla_llvm_disable_expensive_passes=true")
"""XLA flags of the test session and its subprocesses: compile time before code speed."""

os.environ["XLA_FLAGS"] = " ".join(
    [os.environ.get("XLA_FLAGS", ""), *TEST_COMPILE_FLAGS,
     *(() if fusion_emitters_wanted() else ("--xla_cpu_use_fusion_emitters=false",))]).strip()

from hemp_env.envs.field.plan_cache import PLAN_CACHE_VARIABLE  # noqa: E402

TEST_CACHE = Path(os.environ.get("HEMP_ENV_TEST_CACHE",
                                 Path.home() / ".cache" / "hemp_env" / "tests"))
COMPILATION_CACHE = TEST_CACHE / "jax"
PLAN_CACHE = TEST_CACHE / "plans"
os.environ[PLAN_CACHE_VARIABLE] = str(PLAN_CACHE)
COMPILATION_CACHE_MAX_BYTES = 4 * 1024**3

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", str(COMPILATION_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
jax.config.update("jax_compilation_cache_max_size", COMPILATION_CACHE_MAX_BYTES)
