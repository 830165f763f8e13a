"""tests/benchmarks/bench_check.py's verdict: a figure worse than its baseline's tolerance is
named REGRESSED, one within it is ok, one without a baseline is new. (The measurement itself is
`make bench-check`'s; its own end-to-end check is `--inject-estimate-sleep-ms 6`.)"""

import pytest

from tests.benchmarks import bench_check

pytestmark = pytest.mark.sim_clock


def baseline_of(figures: dict) -> dict:
    return {"figures": {name: {"value": v, "tolerance": bench_check.TOLERANCE[name],
                               "commit": "abc1234"} for name, v in figures.items()}}


def test_a_figure_past_its_tolerance_is_named_and_the_others_are_ok():
    now = {name: 1.0 for name in bench_check.TOLERANCE}
    base = baseline_of(now)
    slower = {**now, "cycle_p50_bd": 1.0 * bench_check.TOLERANCE["cycle_p50_bd"] + 0.01,
              "cycle_p99_bd": 2.0,
              "solver_p99_bd": 0.5 * bench_check.TOLERANCE["solver_p99_bd"]}   # within
    lines, regressed = bench_check.compare(base, slower)
    assert regressed == ["cycle_p50_bd", "cycle_p99_bd"]
    verdicts = {line.split()[0]: line.split()[-1] for line in lines[1:]}
    assert verdicts["cycle_p99_bd"] == "REGRESSED" and verdicts["solver_p99_bd"] == "ok"
    assert bench_check.compare(base, now)[1] == []


def test_a_figure_without_a_baseline_is_new_not_regressed():
    now = {name: 1.0 for name in bench_check.TOLERANCE}
    base = baseline_of({k: v for k, v in now.items() if k != "click_preview_bd"})
    lines, regressed = bench_check.compare(base, now)
    assert regressed == []
    assert any(line.startswith("click_preview_bd") and line.endswith("new (no baseline)")
               for line in lines)
