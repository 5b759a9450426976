"""The long commands' watchdog (agents.common.watchdog): a silent process ends with the stacks of
every thread, its checkpoint and one line; a beating one runs on."""

import io
import subprocess
import sys
import time
from pathlib import Path

import pytest

from agents.common import watchdog
from agents.common.watchdog import WATCHDOG_VARIABLE, WEDGED_EXIT_CODE, Watchdog

ROOT = Path(__file__).resolve().parents[1]

WEDGED = """
import threading, sys
from agents.common.watchdog import on_stall, watch
with watch("demo", float(sys.argv[1])):
    on_stall(lambda: "runs/demo/checkpoints/ckpt_7_steps.zip")
    threading.Event().wait()   # a wedge: every thread parked, nothing printed
"""

BEATING = """
import time
from agents.common.watchdog import beat, watch
with watch("demo", 0.5):
    for _ in range(30):
        time.sleep(0.05)
        beat()
print("finished")
"""


def _python(code: str, *args: str, env: dict | None = None, timeout: float = 60.0):
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=timeout)


def test_wedged_command_ends_with_stacks_checkpoint_and_one_line():
    started = time.monotonic()
    result = _python(WEDGED, "0.5")
    elapsed = time.monotonic() - started
    assert result.returncode == WEDGED_EXIT_CODE
    assert elapsed < 30.0
    # faulthandler's dump of every thread, the main one parked in Event.wait
    assert "most recent call first" in result.stderr and "in wait" in result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("error: demo made no progress for")
    assert "checkpoint runs/demo/checkpoints/ckpt_7_steps.zip" in last
    assert WATCHDOG_VARIABLE in last


def test_beating_command_runs_to_its_end():
    result = _python(BEATING)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "finished"


def test_stall_action_that_fails_or_hangs_is_reported(monkeypatch):
    exits = []

    def fire(action):
        stream = io.StringIO()
        dog = Watchdog("demo", 1.0, stream=stream, exit=exits.append)
        dog.stall_action = action
        dog.fire(2.0)
        return stream.getvalue().strip().splitlines()[-1]

    def broken():
        raise RuntimeError("donated buffer")

    assert "no checkpoint (RuntimeError: donated buffer)" in fire(broken)
    monkeypatch.setattr(watchdog, "STALL_ACTION_S", 0.2)
    assert "saving did not finish" in fire(lambda: time.sleep(5))
    assert "no checkpoint (nothing to save)" in fire(None)
    assert exits == [WEDGED_EXIT_CODE] * 3


@pytest.mark.parametrize("value", ["soon", "-1"])
def test_bad_watchdog_variable_is_one_error_line(monkeypatch, capsys, value):
    monkeypatch.setenv(WATCHDOG_VARIABLE, value)

    @watchdog.watched("demo")
    def main() -> int:
        raise AssertionError("must not run")

    assert main() == 2
    assert capsys.readouterr().err.strip() == (
        f"error: {WATCHDOG_VARIABLE}={value!r}: expected seconds >= 0 (0: no watchdog)")


def test_zero_switches_the_watchdog_off(monkeypatch):
    monkeypatch.setenv(WATCHDOG_VARIABLE, "0")
    with watchdog.watch("demo") as dog:
        assert dog is None
        watchdog.beat()  # no-op without a watchdog


TRAIN_WEDGED = """
import sys, threading
import agents.sb3.callbacks as callbacks
from agents.common import watchdog
from agents.train import main

step = callbacks.StopOnRequest._on_step

def wedge(self):
    if self.num_timesteps >= 256:      # training has begun: now the process wedges
        watchdog._active.timeout_s = 1.0
        threading.Event().wait()
    return step(self)

callbacks.StopOnRequest._on_step = wedge
sys.exit(main(sys.argv[1:]))
"""


@pytest.mark.slow
def test_wedged_training_saves_a_checkpoint_that_resumes(tmp_path):
    """A training run that wedges mid-learn ends with the stacks, a checkpoint saved by its
    watchdog and the line; `--resume` continues from that checkpoint."""
    from training_runs import TrainRunner

    from agents.sb3.checkpoints import latest_checkpoint

    runner = TrainRunner()
    run_dir = tmp_path / "wedged"
    tiny = ["--algo", "ppo", "--n-envs", "4", "--hyperparams", "n_steps=64", "batch_size=128",
            "n_epochs=1", "--eval-freq", "0", "--checkpoint-freq", "100000",
            "--final-eval-episodes", "0", "--episode-steps", "60", "--no-progress-bar"]
    result = subprocess.run([sys.executable, "-c", TRAIN_WEDGED, "--total-timesteps", "1024",
                             "--run-dir", str(run_dir), *tiny], cwd=ROOT,
                            env=runner.env(), capture_output=True, text=True, timeout=600)
    assert result.returncode == WEDGED_EXIT_CODE, result.stderr[-3000:]
    assert "in wedge" in result.stderr  # the wedged main thread's stack
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("error: train.py made no progress for") and "checkpoint " in last
    checkpoint = latest_checkpoint(run_dir)
    assert checkpoint is not None and checkpoint[1] >= 256
    resumed = runner.train("--resume", str(run_dir), "--total-timesteps", "1024",
                           "--no-progress-bar", "--final-eval-episodes", "0")
    assert resumed.returncode == 0, resumed.stderr[-3000:]
