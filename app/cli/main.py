"""Command line: `python -m app <command>` (or the `shapeservo` console script).

Exit status: 0 done, 1 the run failed (e.g. a fault), 2 invalid input (the message names the key).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from app.config import ConfigError, to_dict
from drivers.interfaces import DeviceError


def _seconds(t: float | None) -> str:
    return "not reached" if t is None else f"{t:.2f} s"


def _experiment(args) -> int:
    from app.config.reference_shape import reference_lengths
    from app.config.robot_model import model_from_config
    from app.runs.experiment import run_experiment
    from app.runs.results import write_outputs

    cfg = _load(args, args.scenario, need_reference=True)
    ref_lengths = reference_lengths(cfg, model_from_config(cfg))   # refused: no folder made
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(to_dict(cfg), indent=2) + "\n")
    from app.runs.run_mcap import mcap_available

    no_mcap = mcap_available()
    if no_mcap and args.foxglove_port is not None:
        raise ConfigError("--foxglove-port: "
                          + no_mcap.replace("run.mcap not written", "no live view"))
    if no_mcap:
        print(f"note: {no_mcap}", file=sys.stderr)
    if args.foxglove_port is not None:
        print(f"live in Foxglove: ws://127.0.0.1:{args.foxglove_port}", flush=True)
    result = run_experiment(cfg, log_path=out / "log.csv", ref_lengths=ref_lengths,
                            mcap_path=None if no_mcap else out / "run.mcap",
                            foxglove_port=args.foxglove_port)
    write_outputs(cfg, result, out, Path(args.scenario).stem, write_log=False)
    m = result.metrics
    ss = m["steady_state"]
    truth = ("" if m["truth"] is None else
             f"truth tip {m['truth']['tip_error_mm']:.2f} mm, ")
    print(f"{Path(args.scenario).name}: converged={m['converged']} "
          f"task {ss['task_px']:.2f} px / {ss['task_mm']:.2f} mm, "
          f"settling {_seconds(m['settling_time_s']['stringent'])}, {truth}"
          f"{m['sim_seconds'] / max(m['wall_seconds'], 1e-9):.1f}x real time")
    tracking = m.get("tracking")
    if tracking is not None and tracking["mean_mm"] is not None:
        print(f"tracking after {tracking['after_s']:g} s: mean {tracking['mean_mm']:.2f} mm, "
              f"p95 {tracking['p95_mm']:.2f} mm, max {tracking['max_mm']:.2f} mm, lag "
              f"{tracking['lag_s']:.1f} s, {tracking['skipped']} goals skipped")
    for span in (tracking or {}).get("unreachable", []):
        print(f"skipped {span['from_s']:g}-{span['to_s']:g} s (the last reachable reference "
              f"held): {span['why']}", file=sys.stderr)
    mcap_error = (m.get("run_mcap") or {}).get("error")
    print(f"wrote {out / 'metrics.json'}, {out / 'log.csv'}, {out / 'plot.png'}"
          + ("" if no_mcap or mcap_error else f", {out / 'run.mcap'}"))
    if mcap_error:
        print(f"{mcap_error} (the run itself is in log.csv and metrics.json)", file=sys.stderr)
    if result.fault:
        print(f"fault: {result.fault}", file=sys.stderr)
        return 1
    return 1 if mcap_error else 0


def _amorph(args) -> int:
    from app.cli.amorph import run

    return run(args)


def _task(args) -> int:
    from app.cli.sweep_commands import task

    return task(args)


def _compare(args) -> int:
    from app.cli.sweep_commands import compare

    return compare(args)


def _calibrate(args) -> int:
    from app.cli.calibrate import calibrate_camera_command, calibrate_tendons_command
    from app.cli.sweep_options import sweep_options
    from app.runs.sweep import SweepOptions

    cfg = _load(args, args.config)
    options = sweep_options(args)
    if args.what == "reach":
        from app.runs.reach_identification import identify_reach_command
        return identify_reach_command(cfg, Path(args.out), options)
    if options != SweepOptions():
        raise ConfigError("--backend, --jobs, --address, --resume, --verbose: only for "
                          "calibrate reach (a sweep)")
    if args.what == "camera":
        return calibrate_camera_command(cfg, Path(args.out), args.settle_s)
    return calibrate_tendons_command(cfg, Path(args.out), args.length_m)


def _load(args, path, need_reference: bool = False):
    """The configuration at path, with --calibration applied."""
    from app.cli.calibrate import load_with_calibration

    return load_with_calibration(args, path, need_reference)


def _devices(args) -> int:
    if args.action == "reboot":
        from app.cli.devices_reboot import run
    elif args.action == "setup":
        from app.cli.devices_setup import run
    else:
        if args.ids:
            raise ConfigError(f"devices: servo ids ({' '.join(map(str, args.ids))}) go with "
                              "`devices reboot`")
        from app.cli.devices import run

    return run(args)


def _paper(args) -> int:
    from app.cli.sweep_commands import paper

    return paper(args)


def _review(args) -> int:
    from app.cli.review import run

    return run(args)


def _serve(args) -> int:
    import time

    from app.ui.operator_app import OperatorApp

    task = None
    if args.task is not None:
        from app.tasks.task_file import load_task

        task = load_task(args.task)
        if args.config is not None:
            task = dataclasses.replace(task, config=_load(args, args.config))
        cfg = task.config
        from app.tasks.runner import check_waypoints

        check_waypoints(task)     # a waypoint out of reach (for this robot) is refused at once
    else:
        cfg = _load(args, args.config)
    from app.ui.web_access import LOOPBACK_HOSTS

    if args.host not in LOOPBACK_HOSTS:
        print(f"warning: serving on {args.host}: anyone with the URL below (it holds the token) "
              "can move the robot", file=sys.stderr)
    if args.foxglove_port is not None:
        from app.runs.run_mcap import mcap_available

        no_mcap = mcap_available()
        if no_mcap:
            raise ConfigError("--foxglove-port: "
                              + no_mcap.replace("run.mcap not written", "no live view"))
    app = OperatorApp(cfg, host=args.host, port=args.port, task=task)
    failed = None
    try:   # from here on, whatever happens (Ctrl-C included), the app closes and the robot holds
        what = ("simulated robot and camera" if cfg.devices.simulated else
                "the digital twin: simulated robot and camera, Dynamixel driver on an emulated "
                "bench" if cfg.devices.is_twin else
                f"camera {cfg.devices.camera.type}, actuator {cfg.devices.actuator.type}")
        print(f"shapeservo: open {app.url} in a browser ({what}); Ctrl-C quits", flush=True)
        print(f"control thread at {cfg.controller.rate_hz:g} Hz: {app.thread.wait_scheduled()}",
              flush=True)
        if args.record is not None:
            print(f"recording to {app.runtime.start_recording(args.record)}", flush=True)
        if args.foxglove_port is not None:
            live = app.runtime.start_live_view(args.foxglove_port, app.access)
            print(f"live in Foxglove: {live}", flush=True)
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        failed = app.close()
    if failed:
        print(f"shapeservo: stopped, but the last hold failed: {failed}", file=sys.stderr)
        return 1
    print("shapeservo: stopped; the robot holds", flush=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from app.cli.sweep_options import add_sweep_arguments

    parser = argparse.ArgumentParser(
        prog="shapeservo", description=__doc__.splitlines()[0],
        epilog="Without a command: serve the operator app in the browser.")
    parser.add_argument("--config", help="robot, camera and devices (TOML; see static/robots/)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="address to listen on (default 127.0.0.1: this machine only)")
    parser.add_argument("--port", type=int, default=8080, help="port (an error if taken)")
    parser.add_argument("--task", help="load a task: its world, robot and waypoints "
                                       "(static/tasks/)")
    parser.add_argument("--calibration", help="a camera calibration file to apply "
                                              "(what `calibrate camera` writes)")
    parser.add_argument("--record", metavar="DIR",
                        help="record from the start (the app's Recording panel's formats)")
    parser.add_argument("--foxglove-port", type=int, default=None, metavar="PORT",
                        help="serve the run's topics live to Foxglove on ws://127.0.0.1:PORT "
                             "(with --host beyond loopback: on that host, behind the token)")
    parser.set_defaults(func=_serve)
    sub = parser.add_subparsers(dest="command")
    exp = sub.add_parser("experiment", help="run one servo experiment in simulation")
    exp.add_argument("scenario", help="scenario TOML file")
    exp.add_argument("--out", required=True, help="output folder")
    exp.add_argument("--calibration", default=argparse.SUPPRESS,
                     help="a camera calibration file to apply")
    exp.add_argument("--foxglove-port", type=int, default=None,
                     help="serve the run's topics live to Foxglove on ws://127.0.0.1:PORT")
    exp.set_defaults(func=_experiment)
    am = sub.add_parser("amorph", help="solve a reference shape for an end-effector goal")
    am.add_argument("--scenario", help="robot and camera (scenario TOML; defaults if omitted)")
    goal = am.add_mutually_exclusive_group(required=True)
    goal.add_argument("--goal-point-m", nargs=3, type=float, metavar=("X", "Y", "Z"),
                      help="goal in the camera frame (m)")
    goal.add_argument("--goal-pixel", nargs=2, type=float, metavar=("U", "V"),
                      help="goal pixel; needs --goal-depth-m or --plane")
    depth = am.add_mutually_exclusive_group()
    depth.add_argument("--goal-depth-m", type=float, metavar="Z", help="depth Z of the pixel (m)")
    depth.add_argument("--plane", action="store_true",
                       help="intersect the pixel's ray with the robot's plane")
    am.add_argument("--balance", choices=["curvature", "length", "none"], default="curvature")
    am.add_argument("--tangent", nargs=3, type=float, metavar=("X", "Y", "Z"),
                    help="desired end-effector direction in the camera frame")
    am.add_argument("--tangent-weight", type=float,
                    help="weight of the tangent (default: a hard constraint)")
    am.add_argument("--obstacles", help="obstacle file (TOML)")
    am.add_argument("--clearance-m", type=float, default=0.035)
    am.add_argument("--max-bend-deg", type=float, default=90.0)
    am.add_argument("--time-budget-ms", type=float, metavar="MS",
                    help="answer within about this time, giving up if need be (default: none)")
    am.add_argument("--json", action="store_true", help="print one JSON object")
    am.set_defaults(func=_amorph)
    task = sub.add_parser("task", help="run a task (pick, pour, pull) in simulation, on the "
                                     "digital twin or on the robot")
    task.add_argument("task", help="task TOML file (see static/tasks/)")
    task.add_argument("--trials", type=int, default=1)
    task.add_argument("--first-seed", type=int, default=0)
    task.add_argument("--out", required=True, help="output folder")
    task.add_argument("--config", help="run on this configuration's robot and devices (e.g. "
                                       "static/robots/twin_two_sections.toml) instead of the "
                                       "task file's")
    add_sweep_arguments(task)
    task.set_defaults(func=_task)
    dev = sub.add_parser("devices", help="list cameras and serial ports; check the configured "
                                         "devices (exit 1 when one does not answer)")
    dev.add_argument("action", nargs="?", choices=["reboot", "setup"],
                     help="reboot: reboot servos whose hardware error latched and restore them "
                          "(their turns from the saved positions), as Recover in the app; "
                          "setup: set up a new servo (found at any id and baud rate)")
    dev.add_argument("ids", nargs="*", type=int,
                     help="reboot: the servo ids (default: every configured servo)")
    dev.add_argument("--config", default=argparse.SUPPRESS,
                     help="robot, camera and devices (TOML)")
    dev.add_argument("--json", action="store_true", help="print one JSON object")
    dev.add_argument("--port", help="setup: the serial port (e.g. /dev/ttyUSB0)")
    dev.add_argument("--id", type=int, help="setup: the id to give the new servo")
    dev.add_argument("--baudrate", type=int, default=1_000_000,
                     help="setup: its baud rate (default 1000000)")
    dev.add_argument("--return-delay-us", type=int, default=0,
                     help="setup: its return delay time in us (default 0)")
    dev.add_argument("--direction", type=int, default=1, choices=[1, -1],
                     help="setup: 1, or -1 for a servo mounted the other way (drive mode)")
    dev.add_argument("--dry-run", action="store_true",
                     help="setup: say what would be written, write nothing")
    dev.add_argument("--release", action="store_true",
                     help="turn the torque of every configured servo off (tendons go slack)")
    dev.set_defaults(func=_devices)
    cal = sub.add_parser("calibrate", help="calibrate the camera pose or the tendon zeros, or "
                                           "identify what the tendons can hold (reach)")
    cal.add_argument("what", choices=["camera", "tendons", "reach"])
    cal.add_argument("--config", default=argparse.SUPPRESS,
                     help="robot, camera and devices (TOML)")
    cal.add_argument("--out", required=True, help="the file to write (TOML)")
    cal.add_argument("--settle-s", type=float, default=1.5,
                     help="camera: wait this long at each pose before looking (default 1.5)")
    cal.add_argument("--length-m", type=float,
                     help="tendons: the length every section has now, the robot straight "
                          "(default: each section's shortest)")
    add_sweep_arguments(cal)
    cal.set_defaults(func=_calibrate)
    cmp = sub.add_parser("compare", help="every servo law on the same references, on the "
                                         "ideal and the realistic plant, side by side")
    cmp.add_argument("--out", required=True, help="output folder")
    cmp.add_argument("--references", type=int, default=20, help="per robot (default 20)")
    cmp.add_argument("--duration-s", type=float, default=20.0, help="per run (default 20)")
    cmp.add_argument("--laws", nargs="+", default=["paper", "end_effector", "broyden",
                                                   "integral"], help="which laws")
    cmp.add_argument("--profiles", nargs="+", default=["ideal", "realistic"],
                     help="which plants: ideal (PCC), realistic (Cosserat)")
    cmp.add_argument("--sections", nargs="+", type=int, default=[2, 3], choices=[2, 3])
    cmp.add_argument("--from-runs", action="store_true",
                     help="rewrite the table and the figure from DIR's run folders, run nothing")
    cmp.add_argument("--no-mcap", action="store_true",
                     help="no run.mcap per run (about 6.8 MB each at 20 s)")
    add_sweep_arguments(cmp)
    cmp.set_defaults(func=_compare)
    paper = sub.add_parser("paper",
                           help="run the paper's protocol and print its tables beside ours")
    paper.add_argument("--out", default="runs/paper", help="output folder")
    paper.add_argument("--trials", type=int, default=6, help="references per section count")
    paper.add_argument("--profile", choices=["ideal", "realistic"], default="ideal",
                       help="ideal: the PCC plant; realistic: the Cosserat plant and what a "
                            "lab's hardware adds (static/scenarios/realistic_*.toml)")
    paper.add_argument("--no-mcap", action="store_true", help="no run.mcap per run")
    add_sweep_arguments(paper)
    paper.set_defaults(func=_paper)
    review = sub.add_parser("review", help="review a recorded run (run.mcap) in the browser, "
                                           "read-only: no device is opened")
    review.add_argument("recording", help="a run.mcap, or the folder that holds one")
    review.add_argument("--host", default=argparse.SUPPRESS,
                        help="address to listen on (default 127.0.0.1)")
    review.add_argument("--port", type=int, default=argparse.SUPPRESS,
                        help="port (default 8080; an error if taken)")
    review.set_defaults(func=_review)
    from app.cli.export import add_export_parser
    from app.cli.identify import add_identify_parser

    add_export_parser(sub)
    add_identify_parser(sub)
    return parser


def _terminate_as_interrupt() -> None:
    """SIGTERM (a service manager, kill) takes Ctrl-C's path: the robot holds, the devices
    close, and the outputs are written."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return

    def handler(_signum, _frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, handler)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    _terminate_as_interrupt()
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except DeviceError as exc:
        print(f"device error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
