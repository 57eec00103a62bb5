"""Event-based waits for tests: poll a condition, never sleep a fixed time."""
from __future__ import annotations

import time
from collections.abc import Callable

#: Seconds between two looks at the condition.
POLL_S = 0.01


def wait_until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    """Return as soon as ``condition()`` is true; fail the test with ``what`` if it
    is still false after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(POLL_S)
