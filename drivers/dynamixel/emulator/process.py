"""The emulated servos in a process of their own (`EmulatorProcess`), as the twin's bench runs by
default: a freeze or a load of the program under test is then not a freeze of the "servos",
as with hardware (a thread of the app's shared its GIL, its scheduling and its SIGSTOP).

The process serves a DynamixelEmulator on its pty and answers what the bench asks of it on a
pipe (the horns' true angles, power cuts, a servo's hardware error or control table, the goals
beyond the physical stops): each call one pickled message each way, a few tens of microseconds.
It asks for SCHED_FIFO at priority 1 where that is allowed: servos are never starved by the
PC's other work. It ends when the pipe does (its parent gone).
"""

from __future__ import annotations

import os
import pickle
import struct
import subprocess
import sys
import threading
from pathlib import Path

_HEADER = struct.Struct("<I")
_ROOT = Path(__file__).resolve().parents[3]


def _send(stream, message) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _receive(stream):
    head = stream.read(_HEADER.size)
    if len(head) < _HEADER.size:
        raise EOFError("the emulator's pipe closed")
    (size,) = _HEADER.unpack(head)
    return pickle.loads(stream.read(size))


class ServoProxy:
    """One servo of an EmulatorProcess: what tests and the bench ask of it."""

    def __init__(self, process: EmulatorProcess, servo_id: int):
        self._process, self.servo_id = process, servo_id

    def inject_hardware_error(self, bits: int = 0x20) -> None:
        self._process._call("servo_call", self.servo_id, "inject_hardware_error", (bits,))

    @property
    def table(self) -> bytes:
        """A copy of its control table, read now."""
        return self._process._call("servo_table", self.servo_id)


class EmulatorProcess:
    """DynamixelEmulator's interface as the twin uses it, the servos in a child process."""

    def __init__(self, *args, **kwargs):
        """The arguments of DynamixelEmulator."""
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(_ROOT), env.get("PYTHONPATH")]))
        self._child = subprocess.Popen(
            [sys.executable, "-m", "drivers.dynamixel.emulator.process"],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, start_new_session=True)
        self._lock = threading.Lock()
        self._closed = False
        self._final: dict = {}
        self.port = self._call("open", args, kwargs)

    def _call(self, *message):
        with self._lock:
            if self._closed:
                raise RuntimeError("the emulator process has been closed")
            _send(self._child.stdin, message)
            ok, value = _receive(self._child.stdout)
        if not ok:
            raise value
        return value

    def __enter__(self) -> EmulatorProcess:
        self._call("start")
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._closed:
            return
        try:
            # What the bench is asked after it closed (its record of this run) stays readable.
            self._final = {"violations": self.violations, "all_goals": self.all_goals()}
            self._call("close")
        except (EOFError, OSError, RuntimeError):
            pass
        self._closed = True
        try:
            self._child.stdin.close()
            self._child.wait(timeout=5.0)
        except (OSError, subprocess.TimeoutExpired):
            self._child.kill()
            self._child.wait()

    def servo(self, servo_id: int) -> ServoProxy:
        return ServoProxy(self, servo_id)

    def horn(self, servo_id: int) -> float:
        return self._call("call", "horn", (servo_id,))

    def horns(self, ids) -> list[float]:
        """Every horn's true angle (ticks) in one round trip."""
        return self._call("call", "horns", (list(map(int, ids)),))

    @property
    def violations(self) -> dict[int, list]:
        """Every goal a servo took beyond its physical stops: {id: [(time, goal, target)]}."""
        if self._closed:
            return self._final.get("violations", {})
        return self._call("get", "violations")

    def all_goals(self) -> dict[int, list]:
        """Every goal each servo took: {id: [(time_s, goal tick)]}."""
        if self._closed:
            return self._final.get("all_goals", {})
        return self._call("call", "all_goals", ())

    def power_cycle(self, ids=None) -> None:
        self._call("call", "power_cycle", (ids,))

    def cut_power(self, ids=None) -> None:
        self._call("call", "cut_power", (ids,))

    def restore_power(self, ids=None) -> None:
        self._call("call", "restore_power", (ids,))


def _serve() -> None:
    from drivers.dynamixel.emulator.bus import DynamixelEmulator

    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
    except (AttributeError, OSError):
        pass                    # not allowed here: normal scheduling, as a thread had
    inbox, outbox = sys.stdin.buffer, sys.stdout.buffer
    emulator = None
    while True:
        try:
            message = _receive(inbox)
        except EOFError:
            break
        kind, rest = message[0], message[1:]
        try:
            if kind == "open":
                emulator = DynamixelEmulator(*rest[0], **rest[1])
                value = emulator.port
            elif kind == "start":
                emulator.__enter__()
                value = None
            elif kind == "close":
                emulator.close()
                emulator, value = None, None
            elif kind == "call":
                value = getattr(emulator, rest[0])(*rest[1])
            elif kind == "get":
                value = getattr(emulator, rest[0])
            elif kind == "servo_call":
                value = getattr(emulator.servo(rest[0]), rest[1])(*rest[2])
            elif kind == "servo_table":
                value = bytes(emulator.servo(rest[0]).table)
            else:
                raise ValueError(f"unknown request {kind!r}")
            _send(outbox, (True, value))
        except Exception as exc:  # noqa: BLE001 - handed to the caller, raised there
            _send(outbox, (False, exc))
    if emulator is not None:
        emulator.close()


if __name__ == "__main__":
    _serve()
