"""The digital twin's bench: emulated X-series servos (drivers.dynamixel.emulator) on a pty, whose
horns wind the tendons of a simulated robot. The real drivers talk to it through the real SDK, as
they would to a U2D2; the simulated plant reads where the horns are (`lengths_m`) and the
simulated camera renders it, so the loop closes through the whole hardware path.

The bench keeps what a real one keeps between two runs of the program: where each horn is, and
how its spools wind the tendons. Its state (every horn's true multi-turn angle, the spools) is
written at close, atomically, and read at the next start; the servos then come up as after a
power-on, each reporting the angle within one turn, so every start exercises the driver's turn
handling. A power cut can be scheduled: at `at_s` after the start the servos go silent with
their torque off for `for_s`, then come back with their RAM reset and their turn count lost.
"""

from __future__ import annotations

import json
import os
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.dynamixel.emulator import Bench, DynamixelEmulator
from drivers.dynamixel.emulator.process import EmulatorProcess
from drivers.dynamixel.spool import SpoolCalibration
from drivers.interfaces import DeviceError


@dataclass(frozen=True)
class PowerCut:
    at_s: float          # after the twin starts
    for_s: float = 1.0   # how long the servos stay unpowered


class DynamixelTwin:
    """The bench. ids (N, T) are the tendon servos; spools, how each horn winds its tendon on a
    new bench (the truth, kept in the state from then on: the driver's calibration may come to
    differ from it, as a lab's does from its robot); the horns' physical stops lie at the
    length stops [length_min_m, length_max_m] (numbers, or (N, T)); extra: {id: start position}
    of the servos on the same bus that wind no tendon (a gripper's)."""

    def __init__(self, ids: np.ndarray, spools: SpoolCalibration, length_min_m,
                 length_max_m, bench: Bench, start_lengths_m: np.ndarray,
                 state_path: Path | None = None, extra: dict[int, int] | None = None,
                 power_cut: PowerCut | None = None, in_process: bool = False):
        self.ids = np.asarray(ids, int)
        self.state_path = None if state_path is None else Path(state_path)
        self.power_cut = power_cut
        state = self._load_state()
        self.spools = spools if state is None or "spools" not in state else SpoolCalibration(
            np.asarray(state["spools"]["length_at_zero_m"], float),
            np.array(state["spools"]["zero_ticks"]),
            state["spools"]["spool_radius_m"], np.array(state["spools"]["directions"], float))
        spools = self.spools
        ends = spools.ticks(np.stack([np.broadcast_to(length_min_m, self.ids.shape),
                                      np.broadcast_to(length_max_m, self.ids.shape)]))
        stops = {int(i): (int(min(a, b)), int(max(a, b))) for i, a, b in
                 zip(self.ids.ravel(), ends[0].ravel(), ends[1].ravel(), strict=True)}
        horns = None if state is None else self._horns_of(state)
        if horns is None:
            start = spools.ticks(np.clip(start_lengths_m, length_min_m, length_max_m))
            horns = {int(i): int(t) for i, t in zip(self.ids.ravel(), start.ravel(), strict=True)}
        # In a process of its own (the default), as servos are a device of their own: the
        # program's load and freezes are not the bench's. in_process: a thread of this one.
        make = DynamixelEmulator if in_process else EmulatorProcess
        self.emulator = make(
            [*map(int, self.ids.ravel()), *(extra or {})], positions={**(extra or {}), **horns},
            bench=bench, horn_limits=stops, operating_mode=4)
        # The program starts: to the servos, as after a power-on (turn count lost).
        self.emulator.power_cycle()
        self._cut_timer: threading.Timer | None = None
        self._closed = False

    @property
    def port(self) -> str:
        """The device path to give the driver."""
        return self.emulator.port

    def start(self) -> DynamixelTwin:
        self.emulator.__enter__()
        if self.power_cut is not None:
            self._cut_timer = threading.Timer(self.power_cut.at_s, self.cut_power,
                                              (self.power_cut.for_s,))
            self._cut_timer.daemon = True
            self._cut_timer.start()
        return self

    def horn_ticks(self) -> np.ndarray:
        """(N, 3) every tendon servo's true horn angle (ticks, multi-turn)."""
        return np.reshape(self.emulator.horns(self.ids.ravel()), self.ids.shape)

    def lengths_m(self) -> np.ndarray:
        """(N, 3) the tendon lengths the horns hold now (m)."""
        return self.spools.lengths(self.horn_ticks())

    def cut_power(self, for_s: float) -> None:
        """The servos lose power for for_s, then come back with their turn count lost."""
        self.emulator.cut_power()
        restore = threading.Timer(for_s, self._power_back)
        restore.daemon = True
        restore.start()

    def _power_back(self) -> None:
        if not self._closed:
            self.emulator.restore_power()

    def _load_state(self) -> dict | None:
        if self.state_path is None or not self.state_path.exists():
            return None
        try:
            state = json.loads(self.state_path.read_text())
            if "spools" in state:
                np.array(state["spools"]["zero_ticks"], float).reshape(self.ids.shape)
            return state
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise DeviceError(f"twin state {self.state_path}: unreadable ({exc}); delete it "
                              "to start a new bench") from exc

    def _horns_of(self, state: dict) -> dict[int, int]:
        try:
            horns = {int(k): int(round(v)) for k, v in state["horn_ticks"].items()}
        except (ValueError, KeyError, TypeError, AttributeError) as exc:
            raise DeviceError(f"twin state {self.state_path}: unreadable ({exc}); delete it "
                              "to start a new bench") from exc
        missing = sorted(set(map(int, self.ids.ravel())) - set(horns))
        if missing:
            raise DeviceError(f"twin state {self.state_path}: no horn angle for servo(s) "
                              f"{missing}; delete it to start a new bench")
        return horns

    def save(self) -> None:
        """Write every horn's true angle (atomically: a crash leaves the old file or the new)."""
        if self.state_path is None:
            return
        horns = {str(int(i)): float(h) for i, h in
                 zip(self.ids.ravel(), self.emulator.horns(self.ids.ravel()), strict=True)}
        # The bench's own record of this run's goals beyond the physical stops (the horn's true
        # angle, torque on): what a torn tendon would have been.
        violations = {str(i): [[t, goal, target] for t, goal, target in v]
                      for i, v in self.emulator.violations.items()}
        tmp = self.state_path.with_name(self.state_path.name + ".tmp")
        with open(tmp, "w") as f:
            sp = self.spools
            json.dump({"horn_ticks": horns,
                       "spools": {"length_at_zero_m": np.asarray(sp.length_at_zero_m,
                                                                 float).tolist(),
                                  "zero_ticks": np.asarray(sp.zero_ticks).tolist(),
                                  "spool_radius_m": float(sp.spool_radius_m),
                                  "directions": np.asarray(sp.directions).tolist()},
                       "violations_last_run": violations}, f, indent=1)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, self.state_path)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._cut_timer is not None:
            self._cut_timer.cancel()
        try:
            self.save()
        finally:
            self.emulator.close()
