"""Helper of the tests that interrupt a long CLI run mid-flight."""

import time
from pathlib import Path

from quadformation import logstore
from quadformation.results import STREAMED


def wait_for_rows(out: Path, rows: int, *, poll: float = 0.1, timeout: float = 120.0) -> None:
    """Wait until the run writing into ``out`` has marked more than ``rows`` rows of its
    streamed log (or ``timeout`` s have passed; the test's own checks then fail)."""
    progress = out / STREAMED / logstore.PROGRESS
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if progress.is_file() and logstore.read_log(out / STREAMED)[1]["rows"] > rows:
            return
        time.sleep(poll)
