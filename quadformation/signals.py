"""SIGTERM handled like Ctrl-C: what schedulers (SLURM, PBS, Kubernetes) and ``timeout`` send
first, before SIGKILL.

Within :func:`sigterm_as_interrupt` a SIGTERM raises :class:`Terminated` in the main thread.
It is a :class:`KeyboardInterrupt`, so every path that keeps partial results on Ctrl-C (the
flight loop of :func:`quadformation.sim.simulate`, a sweep's :func:`quadformation.sweeps.run_sweep`,
the atomic writers) keeps them on SIGTERM too, unchanged; the command line then exits with
:data:`EXIT_TERMINATED` (128 + SIGTERM) instead of Ctrl-C's :data:`EXIT_INTERRUPTED`.

Python runs a signal handler between bytecodes of the main thread: a SIGTERM that arrives
inside a compiled chunk of the loop (250 control updates) is raised when the chunk returns.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator

#: Exit code after Ctrl-C (128 + SIGINT).
EXIT_INTERRUPTED = 128 + signal.SIGINT
#: Exit code after SIGTERM (128 + SIGTERM), as a shell reports a process it ended.
EXIT_TERMINATED = 128 + signal.SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived; the flight or sweep stops as on Ctrl-C and keeps what it has."""

    def __init__(self, message: str = "terminated by SIGTERM"):
        super().__init__(message)


@dataclass
class Received:
    """What :func:`sigterm_as_interrupt` saw: ``terminated`` once a SIGTERM arrived."""

    terminated: bool = False


@contextmanager
def sigterm_as_interrupt() -> Iterator[Received]:
    """Raise :class:`Terminated` on SIGTERM while inside; restore the previous handler after.

    A no-op outside the main thread (only it may set signal handlers). Only the first
    SIGTERM raises: later ones are ignored, so that the partial results get written. That
    matters because ``timeout`` sends SIGTERM to its child and then to the child's whole
    process group, so the main process often receives it twice; SIGKILL still ends the
    process at once (what schedulers send after their grace period).
    """
    seen = Received()
    if threading.current_thread() is not threading.main_thread():
        yield seen
        return

    def handler(signum, frame):
        if seen.terminated:
            return
        seen.terminated = True
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield seen
    finally:
        signal.signal(signal.SIGTERM, previous)
