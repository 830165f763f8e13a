"""The measured tables of README.md and docs/*.md, each rendered from its result file
(tests/benchmarks/results/NAME.json, tests/benchmarks/result_files.py) as markdown: TABLES,
name -> renderer. tests/benchmarks/readme_tables.py puts them between their markers."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from tests.benchmarks.result_files import read_result  # noqa: E402

# The paper's hardware figures (Gandhi et al., Tables 1 and 2; ../shared/DESIGN.md).
PAPER = {2: {"task": "9.5 / 3.6", "config": "10.2 / 3.7", "rise": "4.8", "settle": "12.5"},
         3: {"task": "14.3 / 6.7", "config": "16.8 / 7.5", "rise": "-", "settle": "-"}}


def _source(result: dict, extra: str = "") -> str:
    return (f"*(measured on {result['commit']}, {result['date']}, {result['machine']}; "
            f"1 bd = {result['bd_ms']:.2f} ms{extra})*\n")


def speed() -> str:
    r = read_result("bench_check")
    f, c = r["figures"], r["context"]
    bd = r["bd_ms"]
    from tests.benchmarks.bench_check import TARGET

    rows = [
        ("control cycle (detection + estimation + control), p50", "cycle_p50_bd"),
        ("control cycle, p99", "cycle_p99_bd"),
        ("an experiment's wall time a simulated cycle, 2 sections, run.mcap on",
         "experiment_2_bd_per_cycle"),
        ("the same, 3 sections", "experiment_3_bd_per_cycle"),
        ("reference-shape solver, p99, no obstacle", "solver_p99_bd"),
        ("reference-shape solver, p99, an obstacle beside the robot", "solver_obstacle_p99_bd"),
        ("the same, goals anywhere in reach (reachable or not)", "solver_mixed_obstacle_p99_bd"),
        ("a markerless frame (3 sections, moving), p99", "markerless_frame_p99_bd"),
        ("the Cosserat plant, wall time a 0.1 s period (2 sections)", "cosserat_bd_per_period"),
        ("a sweep's overhead a run (one process)", "sweep_overhead_bd_per_run"),
        ("click-to-preview, the app's part (solve and scene), median", "click_preview_bd"),
    ]
    out = ["| figure | bd | ms | target |", "|---|---|---|---|"]
    for label, key in rows:
        target = TARGET.get(key)
        out.append(f"| {label} | {f[key]:.2f} | {f[key] * bd:.1f} | "
                   f"{'-' if target is None else f'<= {target:g} bd'} |")
    period_ms = f["cosserat_bd_per_period"] * bd
    return (_source(r) + "\n" + "\n".join(out) + "\n\n"
            f"At 10 Hz an experiment runs {100 / (f['experiment_2_bd_per_cycle'] * bd):.1f}x "
            f"(2 sections) and {100 / (f['experiment_3_bd_per_cycle'] * bd):.1f}x (3) real "
            f"time; the Cosserat plant alone {100 / period_ms:.2f}x. With the obstacle, of "
            f"{c['obstacle_goals']} goals {c['reached']} were reached, {c['refused']} refused "
            f"with a reason and {c['gave_up']} given up at the time budget (10 bd: the app's "
            "40 ms where 1 bd is 3.9 ms).\n")


def solver() -> str:
    r = read_result("bench_check")
    f, c, bd = r["figures"], r["context"], r["bd_ms"]
    rows = [("no obstacle", "solver_p50_bd", "solver_p99_bd", None),
            ("an obstacle beside the robot", "solver_obstacle_p50_bd", "solver_obstacle_p99_bd",
             c)]
    if "solver_mixed_obstacle_p99_bd" in f:
        rows.append(("goals anywhere in reach, reachable or not; the obstacle beside",
                     "solver_mixed_obstacle_p50_bd", "solver_mixed_obstacle_p99_bd",
                     {k: c[f"mixed_{k}"] for k in ("reached", "refused", "gave_up")}))
    out = ["| goals | median (ms; bd) | p99 (ms; bd) | reached / refused / given up |",
           "|---|---|---|---|"]
    for label, p50, p99, counts in rows:
        tally = (f"{c['solver_goals']} / 0 / 0" if counts is None else
                 f"{counts['reached']} / {counts['refused']} / {counts['gave_up']}")
        out.append(f"| {label} | {c[p50] * bd:.2f}; {c[p50]:.2f} | {f[p99] * bd:.1f}; "
                   f"{f[p99]:.2f} | {tally} |")
    note = ""
    if "mixed_reachable_gave_up" in c:
        note = ("\nOf the goals anywhere in reach, each one given up that a solve without the "
                "obstacle reaches was solved again with the obstacle and no time budget: "
                f"{c['mixed_reachable_gave_up']} reached (a reachable goal given up).\n")
    return _source(r) + "\n" + "\n".join(out) + "\n" + note


def tapered() -> str:
    r = read_result("tapered")
    labels = {"pcc": "PCC plant, sampled references",
              "realistic": "realistic Cosserat profile, taught references, camera calibrated",
              "niti": "NiTi robot of fixed-length sections (3 tendons a section from the base), "
                      "PCC plant with slack-aware statics, sampled references",
              "niti_cosserat": "the same NiTi robot on the Cosserat plant (a stiff rod, 4 g of "
                               "disks a section, under gravity, tendons of 10 kN/m, gain 1), "
                               "sampled references"}
    out = ["| bench | converged | task space (px / mm) | configuration space (px / mm) | "
           "settling, 10 % (s) | true tip, mean / max (mm) | wall |",
           "|---|---|---|---|---|---|---|"]
    sources, notes = [], []
    for key, label in labels.items():
        x = r["profiles"].get(key)
        if x is None:
            continue
        sources.append(f"{label}: " + _source(x).strip())

        def pm(k, x=x):
            return "-" if x.get(k) is None else f"{x[k][0]:.2f} ± {x[k][1]:.2f}"
        task = "-" if x.get("task_px") is None else f"{pm('task_px')} / {pm('task_mm')}"
        config = "-" if x.get("config_px") is None else \
            f"{pm('config_px')} / {pm('config_mm')}"
        tip = "-" if x.get("tip_mean_mm") is None else \
            f"{x['tip_mean_mm']:.2f} / {x['tip_max_mm']:.2f}"
        out.append(f"| {label} | {x['converged']} / {x['references']} "
                   f"({100 * x['converged'] / x['references']:.0f} %) | {task} | {config} | "
                   f"{pm('settling_s')} | {tip} | {x['wall_s']:.0f} s |")
        if "within_3px_3mm" in x:
            w = x["within_3px_3mm"]
            notes.append(f"- {label}: within 3 px and 3 mm at the end, task space {w['task']}, "
                         f"configuration space {w['config']} of {x['references']} (max "
                         f"{x['task_px_max']:.2f} px / {x['task_mm_max']:.2f} mm task, "
                         f"{x['config_px_max']:.2f} px / {x['config_mm_max']:.2f} mm "
                         "configuration)")
        notes += [f"- not converged ({label}): {u['reference']}, task {u['task_px']:.1f} px / "
                  f"{u['task_mm']:.1f} mm; {u['fault'] or 'no fault'}" for u in x["unconverged"]]
    return ("\n".join(sources) + "\n\n" + "\n".join(out) + "\n"
            + ("\n" + "\n".join(notes) + "\n" if notes else ""))


def _pm(pair, digits: int = 2) -> str:
    return f"{pair[0]:.{digits}f}"


def paper() -> str:
    r = read_result("paper_ideal")
    s2, s3 = r["summary"]["2_sections"], r["summary"]["3_sections"]

    def both(s, a, b):
        return f"{_pm(s['steady_state'][a])} / {_pm(s['steady_state'][b])}"

    lines = [
        "| | paper, 2 sections | ours, 2 sections | paper, 3 sections | ours, 3 sections |",
        "|---|---|---|---|---|",
        f"| steady state, task space (px / mm) | {PAPER[2]['task']} | "
        f"{both(s2, 'task_px', 'task_mm')} | {PAPER[3]['task']} | "
        f"{both(s3, 'task_px', 'task_mm')} |",
        f"| steady state, configuration space (px / mm) | {PAPER[2]['config']} | "
        f"{both(s2, 'config_px', 'config_mm')} | {PAPER[3]['config']} | "
        f"{both(s3, 'config_px', 'config_mm')} |",
        f"| rise time, 90-10 % (s) | {PAPER[2]['rise']} | "
        f"{_pm(s2['rise_time_s']['stringent'], 1)} | - | "
        f"{_pm(s3['rise_time_s']['stringent'], 1)} |",
        f"| settling time, 5 % (s) | {PAPER[2]['settle']} | "
        f"{_pm(s2['settling_time_s']['stringent'], 1)} | - | "
        f"{_pm(s3['settling_time_s']['stringent'], 1)} |",
        f"| converged | | {s2['converged']} / {s2['trials']} | | "
        f"{s3['converged']} / {s3['trials']} |",
    ]
    return (_source(r) + "\n" + "\n".join(lines) + "\n\n"
            f"The true end-effector error (which the image cannot show): "
            f"{_pm(s2['truth_tip_error_mm'])} mm (2 sections) and "
            f"{_pm(s3['truth_tip_error_mm'])} mm (3).\n")


def paper_realistic() -> str:
    r = read_result("paper_realistic")
    s = r["summary"]

    def pm(pair) -> str:
        return f"{pair[0]:.2f} ± {pair[1]:.2f} mm"

    lines = ["| sections | converged | end effector, uncalibrated | calibrated | shape (worst "
             "tip), uncalibrated | calibrated |", "|---|---|---|---|---|---|"]
    for n in (2, 3):
        x = s[f"{n}_sections"]
        u = x["uncalibrated"]
        lines.append(f"| {n} | {x['converged']} / {x['trials']} (uncalibrated "
                     f"{u['converged']} / {x['trials']}) | {pm(u['truth_tip_error_mm'])} | "
                     f"{pm(x['truth_tip_error_mm'])} | {pm(u['truth_shape_error_mm'])} | "
                     f"{pm(x['truth_shape_error_mm'])} |")
    x2, x3 = s["2_sections"], s["3_sections"]
    return (_source(r) + "\n" + "\n".join(lines) + "\n\n"
            f"Calibrated, in the image: task space {_pm(x2['steady_state']['task_px'])} px / "
            f"{_pm(x2['steady_state']['task_mm'])} mm (2 sections) and "
            f"{_pm(x3['steady_state']['task_px'])} px / {_pm(x3['steady_state']['task_mm'])} mm "
            f"(3); settling (5 %) {_pm(x2['settling_time_s']['stringent'], 1)} s and "
            f"{_pm(x3['settling_time_s']['stringent'], 1)} s.\n")


def compare() -> str:
    from app.runs.compare import table_markdown

    r = read_result("compare")
    return _source(r) + "\n" + table_markdown(r["summary"])


def _num(v, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def markerless_loop() -> str:
    out, sources = [
        "| profile, sections | tracking | converged | tip (mm, mean / max) | backbone (mm, % of "
        "length) | task (px) | tracking (ms, p50 / worst p99) | tip against markers (mm, worst; "
        "within 2 mm) |", "|---|---|---|---|---|---|---|---|"], []
    for profile, label in (("ideal", "PCC"), ("realistic", "Cosserat")):
        r = read_result(f"markerless_loop_{profile}")
        sources.append(f"{label}: " + _source(r, f"; {r['references']} references a robot, "
                                                f"{r['duration_s']:g} s each").strip())
        for key, f in r["rows"].items():
            sections, mode = key.split("_", 1)
            d = f.get("against_markers")
            vs = "-" if mode == "markers" else "none converged in both" if d is None else (
                f"{d['worst_mm']:+.2f}; {d['within_2mm']} / {d['references']}")
            out.append(
                f"| {label}, {sections} | {mode} | {f['converged']} / {f['runs']} | "
                f"{_num(f['tip_mean_mm'])} / {_num(f['tip_max_mm'])} | {f['backbone_mm']:.2f} "
                f"({f['backbone_percent']:.2f} %) | {_num(f['task_px'])} | "
                f"{f['tracking_p50_ms']:.1f} / {f['tracking_worst_p99_ms']:.1f} | {vs} |")
    notes = []
    for profile, label in (("ideal", "PCC"), ("realistic", "Cosserat")):
        for key, f in read_result(f"markerless_loop_{profile}")["rows"].items():
            sections, mode = key.split("_", 1)
            for u in f["unconverged"]:
                notes.append(f"- not converged: {label}, {sections} sections, {mode}, reference "
                             f"{u['reference']}: task {u['task_px']:.1f} px; "
                             f"{u['fault'] or 'no fault'}")
    return ("\n".join(sources) + "\n\n" + "\n".join(out) + "\n"
            + ("\n" + "\n".join(notes) + "\n" if notes else ""))


TWIN_BENCHES = {"realistic": "1 Mbps, return delay 500 us, latency 1 ms",
                "slow": "57600 baud, latency 16 ms",
                "noisy": "1 garbled byte in 5,000, 1 lost reply in 500"}


def twin() -> str:
    r = read_result("twin")
    out = ["| bench | converged, fault | settling | true tip error | bus errors | reads failed "
           "| cycle p50 / p99 | goals past the stops |", "|---|---|---|---|---|---|---|---|"]
    for name, label in TWIN_BENCHES.items():
        b = r["benches"].get(name)
        if b is None:
            continue
        out.append(f"| {label}, {b['duration_s']:g} s | {'yes' if b['converged'] else 'no'}, "
                   f"{b['fault'] or 'none'} | {_num(b['settling_s'])} s | "
                   f"{b['tip_error_mm']:.2f} mm | {b['bus_errors']} | {b['replies_missed']} | "
                   f"{b['cycle_p50_ms']:.1f} / {b['cycle_p99_ms']:.1f} ms | {b['violations']} |")
    tasks = ["| task (the realistic bench, one trial) | success | wall time | goals past the "
             "stops |", "|---|---|---|---|"]
    for name, t in r["tasks"].items():
        done = "yes" if t["success"] else f"no: {t['reason']}"
        tasks.append(f"| {name.replace('_', ' ')} | {done} | {t['duration_s']:.1f} s | "
                     f"{t['violations']} |")
    return _source(r) + "\n" + "\n".join(out) + "\n\n" + "\n".join(tasks) + "\n"


def tasks() -> str:
    r = read_result("tasks")
    modes = ("markers", "markerless", "hybrid")
    out = ["| task | " + " | ".join(modes) + " | trial (simulated s: " + " / ".join(modes)
           + ") |", "|---|---|---|---|---|"]
    failures = []
    for name, by_mode in r["rows"].items():
        cells = [f"{by_mode[m]['successes']} / {by_mode[m]['trials']}" for m in modes]
        trial = " / ".join(f"{by_mode[m]['mean_trial_s']:.1f}" for m in modes)
        out.append(f"| {name.replace('_', ' ')} | " + " | ".join(cells) + f" | {trial} |")
        failures += [f"- {name.replace('_', ' ')}, {m}: {n} x {why}" for m in modes
                     for why, n in by_mode[m]["failures"].items()]
    return (_source(r) + "\n" + "\n".join(out) + "\n"
            + ("\nFailed trials:\n" + "\n".join(failures) + "\n" if failures else ""))


def plant() -> str:
    r = read_result("plant")
    out = ["| sections | the Cosserat plant alone (x real time; ms a 0.1 s period) | experiment on "
           "the Cosserat plant (x real time) | experiment on the PCC plant (x real time) | "
           "cycle p50 / p99, PCC (ms) |", "|---|---|---|---|---|"]
    for n in ("2", "3"):
        a, c, q = r["plant_alone"][n], r["experiments"][f"{n}_cosserat"], \
            r["experiments"][f"{n}_pcc"]
        out.append(f"| {n} | {a['x_real_time']:.2f}x; {a['ms_per_period']:.1f} | "
                   f"{c['x_real_time']:.2f}x | {q['x_real_time']:.1f}x | "
                   f"{q['cycle']['p50']:.1f} / {q['cycle']['p99']:.1f} |")
    return (_source(r, f"; {r['seconds']:g} simulated s a run, one core") + "\n"
            + "\n".join(out) + "\n")


APP_VARIANTS = {"shared_cores": "the app and Chromium sharing both cores",
                "split_cores": "the app on core 0, Chromium on core 1",
                "shared_cores_priority_0": "sharing, `--realtime-priority 0` (normal scheduling)"}


def app_in_a_browser() -> str:
    r = read_result("app")
    out = ["| variant | control period p50 / p99 (ms) | overruns | image stream (fps) | "
           "click-to-preview, the app's part, median / max (ms) | seen in the browser, median "
           "(ms) | browser frame, median (ms) |", "|---|---|---|---|---|---|---|"]
    for key, label in APP_VARIANTS.items():
        v = r["variants"].get(key)
        if v is None:
            continue
        out.append(f"| {label} | {v['period_p50_ms']:.2f} / {v['period_p99_ms']:.2f} | "
                   f"{v['overruns']} | {v['stream_fps']:.1f} | "
                   f"{v['click_server_median_ms']:.1f} / {v['click_server_max_ms']:.1f} | "
                   f"{v['click_shown_median_ms']:.0f} | {v['frame_median_ms']:.0f} |")
    v = next(iter(r["variants"].values()))
    return (_source(r, f"; {v['rate_hz']:g} Hz, headless Chromium at {v['viewport'][0]}x"
                       f"{v['viewport'][1]}, WebGL by {v['webgl_renderer']}") + "\n"
            + "\n".join(out) + "\n")


def faults() -> str:
    r = read_result("faults")
    out = ["| fault | to the first hold (ms) | faulted | commands after | resumed |",
           "|---|---|---|---|---|"]
    for f in r["faults"]:
        hold = "never" if f["to_hold_ms"] is None else f"{f['to_hold_ms']:.1f}"
        out.append(f"| {f['fault']} | {hold} | {'yes' if f['faulted'] else 'no'} | "
                   f"{f['commands_after']} | {'yes' if f['resumed'] else 'no'} |")
    lines = "\n".join(out)
    return (_source(r) + "\n" + lines + "\n\n"
            f"{r['held_in_time']} of {len(r['faults'])} held within one period plus the read "
            f"deadline ({r['limit_ms']:.0f} ms): max {r['to_hold_max_ms']:.1f} ms, p99 "
            f"{r['to_hold_p99_ms']:.1f} ms; {r['commands_after']} commands after a fault; "
            f"{r['resumes']} automatic resumes; {r['refused']} of {r['bad_inputs']} bad inputs "
            "(config keys, goals, a path outside the files folder, command lines, task files) "
            "refused with a message"
            + (": not refused: " + "; ".join(r["not_refused"]) if r["not_refused"] else "")
            + ".\n")


def markerless_tracker() -> str:
    r = read_result("markerless_tracker")
    out = ["| robot | at rest: backbone mean (max), mm | every section trusted | moving at the "
           "speed limit: backbone mean, tip median, mm | trusted | a frame p50 / p99 (ms; bd) | "
           "a first frame, from the motors' shape, p50 (ms) |", "|---|---|---|---|---|---|---|"]
    for name, x in r["scenarios"].items():
        bd = x["bd_ms"]
        out.append(f"| {name.split('_')[0]} sections | {x['rest_backbone_mm']:.2f} "
                   f"({x['rest_backbone_max_mm']:.2f}) | {x['rest_trusted']} / "
                   f"{x['references']} | {x['moving_backbone_mm']:.2f}, "
                   f"{x['moving_tip_median_mm']:.2f} | {x['moving_trusted']} / "
                   f"{x['moving_frames']} | {x['frame_ms_p50']:.1f} / {x['frame_ms_p99']:.1f}; "
                   f"{x['frame_ms_p50'] / bd:.1f} / {x['frame_ms_p99'] / bd:.1f} | "
                   f"{x['rest_ms_p50']:.0f} |")
    return _source(r) + "\n" + "\n".join(out) + "\n"


def identify() -> str:
    r = read_result("identify")
    real, sim = r["real"], r["simulated"]
    out = ["| the robot drawn | held out: rms mm (% of the length) | mean / p95 / max mm | "
           "training rms mm | fit |", "|---|---|---|---|---|"]
    for name, label in (("inextensible", "inextensible (core.tendon_statics), as it is"),
                        ("extensible", "extensible (the paper's PCC tendon map)")):
        x = real[name]
        h = x["holdout"]
        out.append(f"| {label} | {h['rms_mm']:.2f} ({h['rms_percent']:.2f} %) | "
                   f"{h['mean_mm']:.2f} / {h['p95_mm']:.2f} / {h['max_mm']:.2f} | "
                   f"{x['train']['rms_mm']:.2f} | {x['fit_s']:.1f} s |")
    x = real["inextensible"]
    return (_source(r) + "\n" + "\n".join(out) + "\n\n"
            f"{x['rows']} rows trained, {x['holdout_rows']} held out. The repeatability floor: "
            f"{x['floor_mm']:.2f} mm rms, over {x['floor_pairs']} pairs of rows whose nine "
            "servos read within 0.1 mm of each other. On the simulated recording with a known "
            f"answer, the angles came back within {sim['angle_error_deg']:.2f} deg, the radii "
            f"within {sim['radius_error_percent']:.2f} %, the slack within "
            f"{sim['slack_error_mm']:.3f} mm, and the held-out error was "
            f"{sim['holdout_rms_mm']:.3f} mm rms against {sim['noise_rms_mm']:.3f} mm of "
            "noise.\n")


def identified_model() -> str:
    r = read_result("identified_model")
    out = ["| the controller's model | converged | settling, 10 % (s) | task space (px / mm) | "
           "configuration space (px / mm) | true tip (mm) |", "|---|---|---|---|---|---|"]
    for name, label in (("drawn", f"drawn (eyelets at {r['drawn_radius_m'] * 1e3:.2f} mm)"),
                        ("identified", f"identified ({r['identified_radius_m'] * 1e3:.2f} mm, "
                                       "its statics in the Jacobian)")):
        x = r[name]
        settle = "-" if x["settling_s"] is None else f"{x['settling_s']:.1f}"
        out.append(f"| {label} | {x['converged']} / {x['references']} | {settle} | "
                   f"{x['task_px']:.2f} / {x['task_mm']:.2f} | {x['config_px']:.2f} / "
                   f"{x['config_mm']:.2f} | {x['tip_mean_mm']:.2f} |")
    return (_source(r) + "\n" + "\n".join(out) + "\n\n"
            f"The twin's eyelets are at {r['true_radius_m'] * 1e3:.2f} mm; identified from "
            f"{r['train_runs']} recorded twin runs of {r['duration_s']:g} s with the drawn "
            f"model; every reference run with both models, {r['duration_s']:g} s each, on the "
            f"wall clock ({r['wall_s']:.0f} s in all).\n")


TABLES = {"speed": speed, "solver": solver, "tapered": tapered, "paper": paper,
          "paper_realistic": paper_realistic,
          "compare": compare, "markerless_loop": markerless_loop, "twin": twin, "tasks": tasks,
          "plant": plant, "app": app_in_a_browser, "faults": faults,
          "markerless_tracker": markerless_tracker, "identify": identify,
          "identified_model": identified_model}
