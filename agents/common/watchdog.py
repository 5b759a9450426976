"""A watchdog for the long commands: no progress for a bounded time ends the process with the
stacks of every thread, a checkpoint where the command can save one, and one clear line.

A command runs inside `watch(name)`; its loops call `beat()` whenever they make progress (an
SB3 env step, a JAX update, an evaluated control step, a finished trial). A thread checks the
time since the last beat; past the timeout it writes the Python stacks of every thread to
stderr (`faulthandler`), runs the stall action the command registered (`on_stall`: training
saves a checkpoint; given `STALL_ACTION_S` to finish, as a wedged XLA runtime can hold it too),
prints one line naming the command, the silence and the checkpoint, and exits with
`WEDGED_EXIT_CODE`. The timeout is `HEMP_ENV_WATCHDOG_S` seconds (default
`DEFAULT_TIMEOUT_S`, which is above the longest single compile or update the commands make on
2 cores; 0 switches the watchdog off).

    with watch("train.py"):
        on_stall(lambda: save_checkpoint(model))
        for update in ...:
            beat()
"""

from __future__ import annotations

import contextlib
import faulthandler
import os
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any, TextIO

WATCHDOG_VARIABLE = "HEMP_ENV_WATCHDOG_S"
DEFAULT_TIMEOUT_S = 1200.0
"""Seconds without a beat before the watchdog ends the process (estimate: the slowest single
step of a command here, the first compile of a training program, takes under 5 min)."""
STALL_ACTION_S = 60.0
"""Seconds the stall action (a checkpoint) may take before the process ends without it."""
WEDGED_EXIT_CODE = 124
"""Exit status of a process the watchdog ended (as coreutils' `timeout` gives)."""


def timeout_from_environment() -> float:
    """`HEMP_ENV_WATCHDOG_S` in seconds (default `DEFAULT_TIMEOUT_S`; 0: off); `ValueError`
    for a value that is not a number >= 0."""
    text = os.environ.get(WATCHDOG_VARIABLE, "").strip()
    if not text:
        return DEFAULT_TIMEOUT_S
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0.0:
        raise ValueError(f"{WATCHDOG_VARIABLE}={text!r}: expected seconds >= 0 (0: no watchdog)")
    return value


class Watchdog:
    """The checking thread of one command (see the module docstring); `timeout_s` > 0."""

    def __init__(self, command: str, timeout_s: float, stream: TextIO | None = None,
                 exit: Callable[[int], Any] = os._exit) -> None:  # noqa: A002
        self.command, self.timeout_s = command, float(timeout_s)
        self.stream = stream if stream is not None else sys.stderr
        self._exit = exit
        self.last_beat = time.monotonic()
        self.stall_action: Callable[[], Any] | None = None
        self._stopped = threading.Event()
        self._thread = threading.Thread(target=self._check, name="hemp-env-watchdog",
                                        daemon=True)

    def start(self) -> Watchdog:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stopped.set()

    def beat(self) -> None:
        self.last_beat = time.monotonic()

    def _check(self) -> None:
        period = min(max(self.timeout_s / 20.0, 0.05), 5.0)
        while not self._stopped.wait(period):
            silent = time.monotonic() - self.last_beat
            if silent > self.timeout_s:
                self.fire(silent)
                return

    def _run_stall_action(self) -> str:
        if self.stall_action is None:
            return "no checkpoint (nothing to save)"
        outcome: dict[str, Any] = {}

        def act() -> None:
            try:
                outcome["result"] = self.stall_action()
            except Exception as err:  # noqa: BLE001 - reported, the process ends anyway
                outcome["error"] = err

        worker = threading.Thread(target=act, name="hemp-env-watchdog-save", daemon=True)
        worker.start()
        worker.join(STALL_ACTION_S)
        if worker.is_alive():
            return f"no checkpoint (saving did not finish in {STALL_ACTION_S:.0f} s)"
        if "error" in outcome:
            return f"no checkpoint ({type(outcome['error']).__name__}: {outcome['error']})"
        return f"checkpoint {outcome.get('result')}"

    def fire(self, silent: float) -> None:
        """Write every thread's stack, run the stall action, print the line and exit."""
        stream = self.stream
        print(f"\n{self.command}: watchdog: the stacks of every thread after {silent:.1f} s "
              "without progress:", file=stream, flush=True)
        try:
            faulthandler.dump_traceback(file=stream, all_threads=True)
        except (AttributeError, ValueError, OSError):  # a stream without a file descriptor
            import traceback

            for ident, frame in sys._current_frames().items():
                print(f"Thread {ident:#x}:", file=stream)
                traceback.print_stack(frame, file=stream)
        saved = self._run_stall_action()
        print(f"error: {self.command} made no progress for {silent:.1f} s (the stacks of every "
              f"thread are above; {saved}); ended by its watchdog ({WATCHDOG_VARIABLE}="
              f"{self.timeout_s:g}, 0 switches it off)", file=stream, flush=True)
        self._exit(WEDGED_EXIT_CODE)


_active: Watchdog | None = None


def beat() -> None:
    """Tell the running command's watchdog that it made progress (no-op without one)."""
    if _active is not None:
        _active.beat()


def on_stall(action: Callable[[], Any] | None) -> None:
    """Register what the watchdog runs before it ends the process (a checkpoint save that
    returns its path), or None; no-op without a watchdog."""
    if _active is not None:
        _active.stall_action = action


@contextlib.contextmanager
def watch(command: str, timeout_s: float | None = None) -> Iterator[Watchdog | None]:
    """Run the block under a watchdog of `timeout_s` seconds (None: `HEMP_ENV_WATCHDOG_S`;
    0: none). Nested `watch` blocks keep the outer watchdog."""
    global _active
    timeout = timeout_from_environment() if timeout_s is None else float(timeout_s)
    if _active is not None or timeout <= 0.0:
        yield _active
        return
    dog = Watchdog(command, timeout).start()
    _active = dog
    try:
        yield dog
    finally:
        dog.stop()
        _active = None


def watched(command: str) -> Callable[[Callable[..., int]], Callable[..., int]]:
    """Decorator of a command's `main`: it runs under `watch(command)`; a bad
    `HEMP_ENV_WATCHDOG_S` is the command's one error line (status 2)."""
    import functools

    def decorate(main: Callable[..., int]) -> Callable[..., int]:
        @functools.wraps(main)
        def run(*args: Any, **kwargs: Any) -> int:
            try:
                timeout = timeout_from_environment()
            except ValueError as err:
                print(f"error: {err}", file=sys.stderr)
                return 2
            with watch(command, timeout):
                return main(*args, **kwargs)

        return run

    return decorate
