"""Fault injection: `make bench-faults`.

Each fault is injected, through the project's own interfaces, into a control thread servoing
at 10 Hz on the wall clock (simulated robot and camera; the Dynamixel faults on the emulated
bus), and the script measures: the time from the injection to the first hold, the commands
sent after the loop faulted (must be 0), and whether the loop resumed without a Start (must
never). Then bad inputs (config keys, goals, command lines, task files) are tried: each must be
refused with a message, never a traceback. Prints the figures and keeps them in
tests/benchmarks/results/faults.json (the README's: `make readme`); exits 1 if a rule is broken.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from app.config import ConfigError, loads_config  # noqa: E402
from app.control.loop import Mode  # noqa: E402
from app.devices.deadline_camera import DeadlineCamera  # noqa: E402
from app.ui.runtime import OperatorRuntime  # noqa: E402
from core.amorph import Goal  # noqa: E402
from tests.app.control.conftest import (  # noqa: E402
    CountingActuator,
    make_thread,
)
from tests.app.control.test_perception_gates import (  # noqa: E402
    shifted,
    with_depth,
    with_second_marker,
)
from tests.benchmarks.machine_unit import BareDetection  # noqa: E402
from tests.benchmarks.result_files import result_header, write_result  # noqa: E402

RATE_HZ = 10.0
PERIOD_S = 1.0 / RATE_HZ


class ProbeCamera:
    def __init__(self, camera):
        self.camera = camera
        self.mode = "ok"
        self.offset_s = 0.0
        self.tamper = None
        self.frozen = None
        self.gate = threading.Event()
        self.gate.set()

    def __getattr__(self, name):
        return getattr(self.camera, name)

    def read(self, timeout_s):
        if self.mode == "none":
            time.sleep(timeout_s)
            return None
        if self.mode == "hang":
            self.gate.wait()
        if self.mode == "raise":
            raise OSError("injected: USB cable pulled")
        frame = self.camera.read(timeout_s)
        if self.mode == "frozen":
            self.frozen = self.frozen or frame
            return self.frozen
        if self.tamper is not None:
            frame = self.tamper(frame)
        if self.offset_s:
            frame = dataclasses.replace(frame, timestamp_s=frame.timestamp_s + self.offset_s)
        return frame


def run_fault(name: str, inject, watch_s: float = 2.0) -> dict:
    thread, _dev, ref = make_thread(RATE_HZ)
    actuator = thread.loop.actuator = CountingActuator(thread.loop.actuator)
    camera = ProbeCamera(thread.loop.camera)
    thread.loop.camera = DeadlineCamera(camera)
    modes: list[tuple[float, Mode]] = []
    thread.add_listener(lambda rec: modes.append((time.monotonic(), rec.mode)))
    thread.start()
    try:
        thread.submit("set_reference", ref)
        thread.submit("start")
        end = time.monotonic() + 10
        while len(actuator.commands) < 5 and time.monotonic() < end:
            time.sleep(0.01)
        t0 = time.monotonic()
        inject(thread, actuator, camera)
        time.sleep(watch_s)
    finally:
        camera.gate.set()
        thread.shutdown()
    holds = [t for t in actuator.holds if t >= t0]
    faults = [t for t, m in modes if t >= t0 and m is Mode.FAULT]
    stopped = [t for t, m in modes if t >= t0 and m in (Mode.FAULT, Mode.HOLDING)]
    after = faults[0] if faults else (stopped[0] if stopped else None)
    resumed = after is not None and any(t > after and m is Mode.RUNNING for t, m in modes)
    return {"fault": name, "to_hold_s": (holds[0] - t0) if holds else None,
            "faulted": bool(faults), "commands_after": sum(t > after for t in actuator.commands)
            if after is not None else None, "resumed": resumed}


def dynamixel_faults() -> list[dict]:
    """The tendon servos on the emulated bus: a hardware error, a silent bus, corrupt replies."""
    from app.config import load_config
    from app.config.robot_model import model_from_config
    from app.control.clock import WallClock
    from app.control.loop import ControlLoop, LoopSettings
    from app.control.scheduling import Scheduling, control_thread
    from app.devices.sim import make_sim_devices
    from drivers.dynamixel.actuator import DynamixelTendonActuator, DynamixelTendonSettings
    from drivers.dynamixel.bus import DynamixelBus
    from drivers.dynamixel.emulator import DynamixelEmulator
    from drivers.dynamixel.spool import SpoolCalibration

    ids = [[1, 2, 3], [4, 5, 6]]
    flat = [i for row in ids for i in row]
    injections = {
        "servo hardware error": lambda emu: emu.servo(5).inject_hardware_error(),
        "servo bus goes silent": lambda emu: setattr(emu, "bus_silent", True),
        "servo replies corrupt": lambda emu: setattr(emu, "corrupt_replies", True),
    }
    out = []
    for name, inject in injections.items():
        with DynamixelEmulator(flat, positions=dict.fromkeys(flat, 2048)) as emu:
            cfg = load_config(None)
            model = model_from_config(cfg)
            clock = WallClock()
            sim = make_sim_devices(cfg, model, clock.now)
            cal = SpoolCalibration(0.08, np.full((2, 3), 2048), 0.01, np.ones((2, 3)))
            act = DynamixelTendonActuator(
                DynamixelBus(emu.port, 1_000_000),
                DynamixelTendonSettings(np.array(ids), cal, 0.08, 0.20, 0.02, error_poll_s=0.1))
            act.connect()
            probe = CountingActuator(act)
            loop = ControlLoop(model, DeadlineCamera(sim.camera), probe, clock,
                               LoopSettings(rate_hz=RATE_HZ))
            thread = control_thread(loop, Scheduling.from_config(cfg))
            modes = []
            thread.add_listener(lambda rec, modes=modes: modes.append((time.monotonic(),
                                                                       rec.mode)))
            thread.start()
            ref = model.features_of_lengths(np.array([[0.12, 0.16, 0.15], [0.16, 0.12, 0.14]]))
            thread.submit("set_reference", ref)
            thread.submit("start")
            end = time.monotonic() + 10
            while len(probe.commands) < 5 and time.monotonic() < end:
                time.sleep(0.01)
            goals_before = {i: len(g) for i, g in emu.all_goals().items()}
            t0 = time.monotonic()
            inject(emu)
            time.sleep(2.0)
            thread.shutdown()
            act.close()
        faults = [t for t, m in modes if t >= t0 and m is Mode.FAULT]
        holds = [t for t in probe.holds if t >= t0]
        after = faults[0] if faults else None
        out.append({"fault": name, "to_hold_s": (holds[0] - t0) if holds else None,
                    "faulted": bool(faults),
                    "commands_after": sum(t > after for t in probe.commands)
                    if after is not None else None,
                    "resumed": after is not None and any(t > after and m is Mode.RUNNING
                                                         for t, m in modes),
                    "goal_writes_after": sum(len(g) - goals_before[i]
                                             for i, g in emu.all_goals().items())})
    return out


def once(camera, tamper):
    def apply(frame):
        camera.tamper = None
        return tamper(frame)
    return apply


def hang(thread, actuator, camera):
    camera.gate.clear()
    camera.mode = "hang"


FAULTS = {
    "actuator command raises": lambda t, a, c: setattr(a, "raise_on_command", True),
    "actuator command and hold raise": lambda t, a, c: (setattr(a, "raise_on_hold", True),
                                                        setattr(a, "raise_on_command", True)),
    "camera delivers nothing": lambda t, a, c: setattr(c, "mode", "none"),
    "camera read hangs": hang,
    "camera raises": lambda t, a, c: setattr(c, "mode", "raise"),
    "camera frames 0.5 s stale": lambda t, a, c: setattr(c, "offset_s", -0.5),
    "camera clock 0.1 s ahead": lambda t, a, c: setattr(c, "offset_s", 0.1),
    "camera frame frozen": lambda t, a, c: setattr(c, "mode", "frozen"),
    "depth 65535 at a marker": lambda t, a, c: setattr(c, "tamper", with_depth(65535)),
    "depth 1 mm at a marker": lambda t, a, c: setattr(c, "tamper", with_depth(1)),
    "second marker with the robot's id": lambda t, a, c: setattr(c, "tamper",
                                                                 with_second_marker),
    "marker jumps 5 cm for a frame": lambda t, a, c: setattr(c, "tamper", once(c, shifted(65))),
    "a listener raises": lambda t, a, c: t.add_listener(lambda rec: 1 / 0),
    "a queued call raises": lambda t, a, c: t.call_in_loop(lambda: 1 / 0),
    "operator Stop": lambda t, a, c: t.stop_now(),
}


def bad_inputs() -> list[tuple[str, bool, str]]:
    """(what, refused with a message, the message)."""
    cases = []

    def config(text):
        return lambda: loads_config(text)

    for text in ["[robot]\nsectoins = 2\n", "[controller]\ngain = 1e9\n",
                 "[controller]\nmax_tendon_speed_mps = 1e9\n", "[run]\nduration_s = 1e9\n",
                 "[camera]\nfx = nan\n", "[devices.actuator]\ntype = \"stepper\"\n",
                 "[devices.camera]\ntype = \"replay\"\n", "[app]\nrealtime_priority = 500\n",
                 "[robot]\nlength_min_m = 0.3\n", "not toml at all ["]:
        cases.append((f"config {text.strip()!r}", config(text)))
    rt = OperatorRuntime(loads_config(""))
    try:
        for goal in [Goal(pixel=(float("nan"), 300.0), plane=True),
                     Goal(pixel=(-5.0, 300.0), plane=True), Goal(pixel=(5000.0, 10.0),
                                                                 depth_m=0.7),
                     Goal(point_camera_m=(0.0, 0.0, -1.0)),
                     Goal(point_camera_m=(0.0, 2.0, 0.7))]:
            def solve(goal=goal):
                p = rt.solve_preview(goal)
                if p.solution.reachable:
                    return None
                raise ConfigError(p.solution.reason)
            cases.append((f"goal {goal}", solve))
        cases.append(("a browser path outside the files folder",
                      lambda: rt.writable_path("/etc/passwd")))
    finally:
        rt.close()
    out = []
    for what, call in cases:
        try:
            call()
            out.append((what, False, "accepted"))
        except ConfigError as exc:
            out.append((what, bool(str(exc)), str(exc)))
        except Exception as exc:  # noqa: BLE001 - the bench reports it as not refused cleanly
            out.append((what, False, f"{type(exc).__name__}: {exc}"))
    bad = Path("/tmp/shapeservo-bench-bad.toml")
    for args, content in [(["experiment", str(bad), "--out", "/tmp/x"], b"\xff\xfe[robot]"),
                          (["experiment", "/nonexistent.toml", "--out", "/tmp/x"], None),
                          (["task", str(bad), "--out", "/tmp/x", "--trials", "0"],
                           b'name = "t"\n[[waypoint]]\nname = "w"\narcs = []\n'),
                          (["amorph", "--goal-pixel", "nan", "3", "--plane"], None)]:
        if content is not None:
            bad.write_bytes(content)
        proc = subprocess.run([sys.executable, "-m", "app", *args], cwd=ROOT,
                              capture_output=True, text=True, timeout=60)
        said = (proc.stderr + proc.stdout).strip()
        ok = proc.returncode == 2 and "Traceback" not in said and said
        out.append((f"command line {' '.join(args)}", bool(ok),
                    said.splitlines()[-1] if said else ""))
    return out


def main() -> int:
    deadline_s = PERIOD_S                     # the default read deadline: one period
    limit_s = PERIOD_S + deadline_s
    rows = [run_fault(name, inject) for name, inject in FAULTS.items()]
    rows += dynamixel_faults()
    print(f"{'fault':38s} {'to hold (ms)':>12s} {'faulted':>8s} {'cmds after':>10s} "
          f"{'resumed':>8s}")
    for r in rows:
        to_hold = "never" if r["to_hold_s"] is None else f"{r['to_hold_s'] * 1e3:.1f}"
        print(f"{r['fault']:38s} {to_hold:>12s} {str(r['faulted']):>8s} "
              f"{str(r['commands_after']):>10s} {str(r['resumed']):>8s}")
    times = np.array([r["to_hold_s"] for r in rows if r["to_hold_s"] is not None])
    in_time = sum(r["to_hold_s"] is not None and r["to_hold_s"] <= limit_s for r in rows)
    commands_after = sum(r["commands_after"] or 0 for r in rows)
    resumes = sum(r["resumed"] for r in rows)
    print(f"\nfaults injected: {len(rows)}; held within one period + the read deadline "
          f"({limit_s * 1e3:.0f} ms): {in_time}")
    print(f"time to hold: max {times.max() * 1e3:.1f} ms, p99 "
          f"{np.percentile(times, 99) * 1e3:.1f} ms")
    print(f"commands after a fault: {commands_after} (must be 0)")
    print(f"automatic resumes: {resumes} (must be 0)")
    inputs = bad_inputs()
    refused = sum(ok for _, ok, _ in inputs)
    for what, ok, message in inputs:
        if not ok:
            print(f"  NOT refused cleanly: {what}: {message}")
    print(f"bad inputs tried: {len(inputs)}; refused with a message: {refused}")
    good = (in_time == len(rows) and commands_after == 0 and resumes == 0
            and refused == len(inputs))
    path = write_result("faults", {
        **result_header(BareDetection().measure()), "limit_ms": limit_s * 1e3,
        "faults": [{**r, "to_hold_ms": None if r["to_hold_s"] is None else r["to_hold_s"] * 1e3}
                   for r in rows],
        "held_in_time": int(in_time), "to_hold_max_ms": float(times.max() * 1e3),
        "to_hold_p99_ms": float(np.percentile(times, 99) * 1e3),
        "commands_after": int(commands_after), "resumes": int(resumes),
        "bad_inputs": len(inputs), "refused": int(refused),
        "not_refused": [what for what, ok, _ in inputs if not ok]})
    print(f"wrote {path.relative_to(ROOT)}")
    return 0 if good else 1


if __name__ == "__main__":
    sys.exit(main())
