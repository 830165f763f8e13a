"""Who operates: one browser client at a time holds the lease; control passes only while the
robot stands, and the operator's going away holds the robot (the caller's job, told by the
return value)."""

from __future__ import annotations

import threading


class OperatorLease:
    """Thread-safe: viser's callback pool asks concurrently."""

    def __init__(self):
        self._lock = threading.Lock()
        self._operator: int | None = None      # the client that operates (viser client id)

    @property
    def operator(self) -> int | None:
        with self._lock:
            return self._operator

    def may_operate(self, client_id: int | None) -> bool:
        """True for the operating client, and for calls that come from no client (this
        process's own code)."""
        with self._lock:
            return client_id is None or client_id == self._operator

    def take(self, client_id: int, moving: bool) -> str | None:
        """Make client_id the operator; why not, in words. moving: the robot is servoing."""
        with self._lock:
            if self._operator == client_id:
                return None
            if self._operator is not None and moving:
                return (f"client {self._operator} operates and the robot is moving: "
                        "control passes only while it stands")
            self._operator = client_id
        return None

    def release(self, client_id: int) -> bool:
        """A client disconnected; True if it was the operator (nobody operates now)."""
        with self._lock:
            if self._operator != client_id:
                return False
            self._operator = None
        return True
