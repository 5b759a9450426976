"""Running train.py in subprocesses for the training tests of both backends: float32 as by
default, the session's persistent XLA compilation cache (`conftest.COMPILATION_CACHE`: only
the first run of a program compiles it), and a run interrupted with Ctrl-C once its first
checkpoint is on disk."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from conftest import COMPILATION_CACHE, COMPILATION_CACHE_MAX_BYTES

ROOT = Path(__file__).resolve().parents[1]


class TrainRunner:
    """`python train.py ...` in float32 with the session's compilation cache."""

    def env(self, **extra: str) -> dict[str, str]:
        return {**os.environ, "JAX_ENABLE_X64": "0",
                "JAX_COMPILATION_CACHE_DIR": str(COMPILATION_CACHE),
                "JAX_COMPILATION_CACHE_MAX_SIZE": str(COMPILATION_CACHE_MAX_BYTES),
                "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0", **extra}

    def train(self, *args: str) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "train.py", *args], cwd=ROOT, env=self.env(),
                              capture_output=True, text=True, timeout=600)

    def interrupt_at_checkpoint(self, run_dir: Path, pattern: str, *args: str
                                ) -> tuple[subprocess.Popen, str, str]:
        """Start a run into `run_dir`, send SIGINT once `checkpoints/` holds a file matching
        `pattern`; (process, stdout, stderr) after it exits."""
        process = subprocess.Popen([sys.executable, "train.py", "--run-dir", str(run_dir),
                                    *args], cwd=ROOT, env=self.env(), stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True)
        deadline = time.time() + 300
        while not list((run_dir / "checkpoints").glob(pattern)):
            assert time.time() < deadline and process.poll() is None
            time.sleep(0.5)
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=120)
        return process, out, err
