"""Test configuration: float64 everywhere so that accuracy assertions are meaningful, and one
persistent XLA compilation cache for the session.

The default float32 path is checked separately in a subprocess (test_simulate_inputs.py).

The cache (`COMPILATION_CACHE`: `$HEMP_ENV_TEST_CACHE`, default `~/.cache/hemp_env/jax`, a
user cache like pip's, so a second checkout on the same machine shares it) is shared by the
parallel workers of pytest-xdist and by the `train.py` subprocesses of the training tests
(`training_runs.py`): a function that two workers, two runs or two sessions compile is compiled
once. Its size limit turns on JAX's file lock around every read and write, which makes it safe
for several processes, and evicts the least recently used entries. Executables are keyed by
their program and compile options, so a changed function is simply compiled anew.
"""

import os
from pathlib import Path

# XLA's older CPU loop emitters compile this project's many small fusions 1.4-2.5x faster at
# the same speed and results to rounding (hemp_env/_compile.py); the package applies them to
# the env's functions, the tests to every function they compile, train.py subprocesses included.
# (importing the package creates no JAX backend, so XLA_FLAGS set here still apply)
import jax  # noqa: E402

from hemp_env._compile import fusion_emitters_wanted  # noqa: E402

if not fusion_emitters_wanted():
    os.environ["XLA_FLAGS"] = " ".join(
        [os.environ.get("XLA_FLAGS", ""), "--xla_cpu_use_fusion_emitters=false"]).strip()

COMPILATION_CACHE = Path(os.environ.get("HEMP_ENV_TEST_CACHE",
                                        Path.home() / ".cache" / "hemp_env" / "jax"))
COMPILATION_CACHE_MAX_BYTES = 4 * 1024**3

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_compilation_cache_dir", str(COMPILATION_CACHE))
jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.1)
jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
jax.config.update("jax_compilation_cache_max_size", COMPILATION_CACHE_MAX_BYTES)
