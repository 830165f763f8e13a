"""The operator's commands to the control loop, from any thread (the UI's callbacks, a task's
sequencer, the watchdog): queued, and applied by the loop at the start of its next cycle.

Two rules keep Stop ahead of everything:
- A Stop is queued first and flagged second; the loop clears the flag before it drains the
  queue. So a Stop is always either drained at this cycle's start or flagged for the cycle in
  flight, which checks the flag before it commands.
- A Start carries how many Stops had been asked for when it was submitted. One that a later
  Stop overtook (pressed in another browser a moment before the Stop) is not applied, whatever
  cycle drains them: the out-of-band Stop latches the actuator after queueing, and only an
  applied Start clears that latch, so no Start pressed before a Stop can clear it.
"""

from __future__ import annotations

import queue
import threading

COMMANDS = ("start", "stop", "set_reference", "follow_reference", "fault", "recover")


class OperatorQueue:
    def __init__(self):
        self._commands: queue.SimpleQueue = queue.SimpleQueue()
        self._stop_flag = threading.Event()
        self._lock = threading.Lock()
        self._stops_asked = 0

    def submit(self, command: str, payload=None) -> None:
        """Queue a command (COMMANDS); ValueError for another."""
        if command not in COMMANDS:
            raise ValueError(f"unknown command {command!r}")
        with self._lock:
            if command == "stop":
                self._stops_asked += 1
            elif command == "start":
                payload = self._stops_asked
            self._commands.put((command, payload))
        if command == "stop":
            self._stop_flag.set()

    @property
    def stop_flagged(self) -> bool:
        """A Stop came since the last drain (the cycle in flight must not command)."""
        return self._stop_flag.is_set()

    def drain(self) -> list[tuple[str, object]]:
        """Every command queued so far, in order; a Start's payload becomes True when a Stop
        submitted after it overtook it (it must not be applied), else False."""
        self._stop_flag.clear()
        out = []
        while True:
            try:
                command, payload = self._commands.get_nowait()
            except queue.Empty:
                break
            out.append((command, payload != self._stops_asked if command == "start"
                        else payload))
        return out
