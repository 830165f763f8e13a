"""Polling for a condition in tests that run the app on the wall clock."""

import time


def wait_for(predicate, timeout_s: float = 10.0, poll_s: float = 0.02) -> bool:
    """True as soon as predicate() holds, False if it still does not after timeout_s."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(poll_s)
    return False
