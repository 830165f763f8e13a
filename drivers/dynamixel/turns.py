"""Turns that survive power: which whole turn each spool is on.

An X-series servo in extended-position mode counts turns only while powered: at power-on, and
whenever its operating mode changes, Present Position falls back to the angle within one turn
(0-4095; the e-Manual, XM430-W350). A 10-12.5 mm spool winds 63-79 mm of tendon a turn, and a
tendon travels 120 mm, so a lost turn puts the length stops 63 mm from the physical ones.

The driver therefore writes every servo's multi-turn position to a file beside the tendons
calibration (at connect, every second while it runs, and at a clean exit; atomically), and at
connect takes each reading to the turn nearest the saved position. A reading that lies more
than MAX_DRIFT_TICKS from every turn of its saved position (the horn was turned by hand while
unpowered, or the file is not this robot's) leaves the turn unknown: that servo is refused.
A reading near the wrong turn (a whole turn by hand) is caught by the second check: the control
loop compares the lengths with the camera's estimate before its first command
(turns_contradicted).
"""

from __future__ import annotations

import json
import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.interfaces import DeviceError

TICKS_PER_TURN = 4096
# A quarter turn: 16-20 mm of tendon, far more than a held servo drifts unpowered, and far
# from the half turn at which the nearest turn becomes a guess.
MAX_DRIFT_TICKS = 1024


@dataclass(frozen=True)
class Unwrapped:
    position: int               # the multi-turn position the horn is at (ticks)
    turns_added: int            # whole turns the servo's own count is short by
    drift_ticks: int            # from the saved position

    @property
    def known(self) -> bool:
        """The turn is taken as known: the reading lies near a turn of the saved position."""
        return self.drift_ticks <= MAX_DRIFT_TICKS

    def describe(self) -> str:
        return ("resolved" if self.turns_added == 0 else
                f"resolved ({self.turns_added:+d} turns lost to power)")


def turns_path(calibration_path: str | Path) -> Path:
    """Where the turns of a tendons calibration file are kept: beside it."""
    p = Path(calibration_path)
    return p.with_name(p.stem + ".turns.json")


def unwrap(reading: int, saved: int) -> Unwrapped:
    """The turn of `reading` (what the servo reports) nearest the saved multi-turn position."""
    turns = round((saved - reading) / TICKS_PER_TURN)
    position = reading + turns * TICKS_PER_TURN
    return Unwrapped(position, turns, abs(position - saved))


def load_turns(path: Path) -> dict[int, int] | None:
    """{servo id: multi-turn position} as last saved, or None if there is no file. A file that
    is there but cannot be read or does not parse raises DeviceError naming it and the fix:
    taken as "no saved turns", every servo would be taken as read, and a servo a turn short
    would have its stops a whole spool turn from the physical ones."""
    try:
        text = path.read_text()
    except FileNotFoundError:
        return None
    except OSError as exc:
        raise DeviceError(f"the spools' turns file {path} cannot be read ({exc}): fix its "
                          "permissions, or put the robot straight and run `python -m app "
                          "calibrate tendons`, which writes it anew") from exc
    try:
        data = json.loads(text)
        return {int(k): int(v) for k, v in data["positions"].items()}
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise DeviceError(f"the spools' turns file {path} is damaged ({type(exc).__name__}: "
                          f"{exc}): the turns it held are lost; put the robot straight and run "
                          "`python -m app calibrate tendons`, which writes it anew") from exc


def save_turns(path: Path, positions: dict[int, int]) -> None:
    """Write atomically (a temporary file renamed over the old one, synced), so that a power
    cut of the PC leaves the old file or the new one, never half of one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    text = json.dumps({"written": time.strftime("%Y-%m-%dT%H:%M:%S"),
                       "positions": {str(k): int(v) for k, v in sorted(positions.items())}})
    with tmp.open("w") as fh:
        fh.write(text + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def resolve_turns(readings: np.ndarray, ids: np.ndarray, saved: dict[int, int] | None,
                  name_of) -> tuple[np.ndarray, dict[int, str]]:
    """(the ticks each servo's own count is short by (N, 3), how each turn was known) for the
    servos' readings (N, 3) and the saved positions. Without a saved position a reading is taken
    as it is (and said so); a servo whose reading lies more than MAX_DRIFT_TICKS from every turn
    of its saved position is refused: DeviceError naming it (name_of(servo)), with the fix."""
    turn_ticks = np.zeros(np.shape(readings), np.int64)
    how: dict[int, str] = {}
    for (k, j), reading in np.ndenumerate(readings):
        servo = int(ids[k, j])
        if saved is None or servo not in saved:
            how[servo] = "as read (no saved turn)"
            continue
        found = unwrap(int(reading), saved[servo])
        if not found.known:
            raise DeviceError(
                f"{name_of(servo)}: its spool's turn is unknown (it reads {reading}, "
                f"{found.drift_ticks} ticks from the nearest turn of its saved position "
                f"{saved[servo]}: moved by hand while unpowered?); put the robot straight and "
                "run `python -m app calibrate tendons`")
        turn_ticks[k, j] = found.turns_added * TICKS_PER_TURN
        how[servo] = found.describe()
    return turn_ticks, how


# The camera's PCC fit gives each tendon's length within a few mm (pixel noise, the tendon
# radius's mismatch, sag); a turn lost or gained is a whole spool circumference (63-79 mm). A
# third of a turn between the two tells a wrong turn from a fit's error with room on both sides.
CAMERA_CHECK_TURN_FRACTION = 1 / 3


def turns_contradicted(measured_m: np.ndarray, camera_m: np.ndarray, ids: np.ndarray,
                       spool_radius_m: float, name_of) -> str | None:
    """The servos whose measured tendon length (N, 3, m) lies a third of a spool turn or more
    from the camera's estimate (N, 3, m), in words with the fix; None when every turn agrees.
    The second check of a turn (after the saved positions): a saved file from another robot,
    or a horn turned a whole turn by hand while unpowered, unwraps cleanly to the wrong turn."""
    measured, camera = np.asarray(measured_m, float), np.asarray(camera_m, float)
    if measured.shape != camera.shape or not np.all(np.isfinite(camera)):
        return None
    turn_m = 2 * np.pi * spool_radius_m
    wrong = np.argwhere(np.abs(measured - camera) > CAMERA_CHECK_TURN_FRACTION * turn_m)
    if not len(wrong):
        return None
    found = "; ".join(f"{name_of(int(ids[k, j]))} reads {measured[k, j] * 1e3:.0f} mm where the "
                      f"camera sees {camera[k, j] * 1e3:.0f} mm" for k, j in wrong)
    return (f"{found}: a spool turn is {turn_m * 1e3:.0f} mm, so its turn is wrong (the saved "
            "turns are not this robot's, or a horn was turned by hand); put the robot straight "
            "and run `python -m app calibrate tendons`")


class TurnsWriter:
    """Writes the turns file on a thread of its own, so that the control thread hands the
    positions over and never waits for the disk (an fsync can take hundreds of ms while a
    browser writes its cache). write_now() writes at once, from the caller's thread (connect
    and close, outside the loop)."""

    def __init__(self, path: Path):
        self.path = path
        self.error: str | None = None
        self._cond = threading.Condition()
        self._pending: dict[int, int] | None = None
        self._pending_seq = 0
        self._halt = False
        self._thread: threading.Thread | None = None
        # One writer of the file at a time (both write the same temporary file), and never an
        # older set of positions over a newer one: each hand-over is numbered.
        self._file_lock = threading.Lock()
        self._seq = 0
        self._written_seq = 0

    def _next_seq(self) -> int:
        self._seq += 1          # under self._cond
        return self._seq

    def _write(self, positions: dict[int, int], seq: int) -> None:
        with self._file_lock:
            if seq < self._written_seq:
                return          # a newer set is on disk already
            save_turns(self.path, positions)
            self._written_seq = seq

    def submit(self, positions: dict[int, int]) -> None:
        with self._cond:
            self._pending = dict(positions)
            self._pending_seq = self._next_seq()
            if self._thread is None:
                self._thread = threading.Thread(target=self._run, name="turns-writer",
                                                daemon=True)
                self._thread.start()
            self._cond.notify()

    def write_now(self, positions: dict[int, int]) -> None:
        """DeviceError when the file cannot be written."""
        with self._cond:
            self._pending = None
            seq = self._next_seq()
        try:
            self._write(positions, seq)
        except OSError as exc:
            raise DeviceError(f"the spools' turns cannot be saved to {self.path}: {exc}") \
                from exc
        self.error = None

    def close(self) -> None:
        with self._cond:
            self._halt = True
            self._cond.notify()
        if self._thread is not None:
            self._thread.join(2.0)

    def _run(self) -> None:
        while True:
            with self._cond:
                self._cond.wait_for(lambda: self._pending is not None or self._halt)
                if self._pending is None:
                    return
                positions, seq, self._pending = self._pending, self._pending_seq, None
            try:
                self._write(positions, seq)
                self.error = None
            except OSError as exc:
                self.error = f"the spools' turns cannot be saved to {self.path}: {exc}"
