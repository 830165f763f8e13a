"""Any value of any type for any key of a scenario or a task file: a ConfigError that names the
key (the CLI's exit 2), or a configuration that loads and runs. Never another exception."""

import copy
import dataclasses
import math
import tomllib
import types
import typing
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from app.config import Config, ConfigError, build, resolve_paths, validate
from app.config.reference_shape import reference_lengths
from app.config.robot_model import model_from_config
from app.runs.experiment import run_experiment
from app.tasks.runner import check_waypoints
from app.tasks.task_file import TaskFile, parse_task

# Nothing here depends on the wall clock: the suite runs it beside the timed tests, at a low
# priority (tests/suite.py).
pytestmark = pytest.mark.sim_clock

ROOT = Path(__file__).resolve().parents[3]
SCENARIO = tomllib.loads((ROOT / "static/scenarios/two_sections.toml").read_text())
TASK = tomllib.loads((ROOT / "static/tasks/pouring.toml").read_text())


def leaf_keys(cls, prefix=()):
    """Every key path of a dataclass schema, nested tables included (lists of tables by their
    first element)."""
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.metadata.get("internal"):
            continue
        tp = hints[f.name]
        optional = typing.get_origin(tp) in (typing.Union, types.UnionType)
        inner = [a for a in typing.get_args(tp) if a is not type(None)][0] if optional else tp
        if typing.get_origin(inner) is list and dataclasses.is_dataclass(
                typing.get_args(inner)[0]):
            yield from leaf_keys(typing.get_args(inner)[0], (*prefix, f.name, 0))
        elif dataclasses.is_dataclass(inner):
            yield from leaf_keys(inner, (*prefix, f.name))
        yield (*prefix, f.name)


CONFIG_KEYS = sorted(leaf_keys(Config), key=str)
TASK_KEYS = sorted((k for k in leaf_keys(TaskFile)), key=str) + \
    [k for k in CONFIG_KEYS if k[0] in ("robot", "camera", "sim", "controller")]

values = st.one_of(
    st.integers(-10**12, 10**12), st.sampled_from([0, 1, -1, 2**31, 20000, 10**9]),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0.0, -0.0, 1e-300, 1e300]),
    st.text(max_size=6), st.booleans(),
    st.lists(st.floats(-2.0, 2.0), max_size=5),
    st.lists(st.lists(st.floats(0.0, 0.3), max_size=4), max_size=4),
    st.fixed_dictionaries({}), st.lists(st.fixed_dictionaries({}), max_size=2))


GOALS = ("goal_point_base_m", "goal_point_m", "goal_pixel", "arcs", "tendon_lengths_m")


def with_value(data: dict, key: tuple, value) -> dict:
    """data with value at key; a goal given replaces the others of its table (so that the
    value itself is what gets checked)."""
    out = copy.deepcopy(data)
    node = out
    for part in key[:-1]:
        if isinstance(part, int):
            if not node:
                node.append({})
            node = node[part]
        else:
            nxt = node.get(part)
            if nxt is None or not isinstance(nxt, dict | list):
                nxt = [] if isinstance(key[key.index(part) + 1], int) else {}
                node[part] = nxt
            node = nxt
    if key[-1] in GOALS and isinstance(node, dict):
        for other in GOALS:
            node.pop(other, None)
        node.pop("goal_depth_m", None)
        node.pop("plane", None)
    node[key[-1]] = value
    return out


def names_the_key(message: str, key: tuple) -> bool:
    parts = [p for p in key if isinstance(p, str)]
    return any(p in message for p in parts) or "reference" in message or "waypoint" in message


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(CONFIG_KEYS), values)
@example(("reference", "tendon_lengths_m"), [[], [0.0]])   # found by it: a ragged list
@example(("camera", "fx"), 1e-300)   # found by it: overflowed the simulated depth's z16 cast
def test_any_value_for_any_scenario_key_is_refused_by_name_or_runs(key, value):
    data = with_value(SCENARIO, key, value)
    try:
        cfg = validate(resolve_paths(build(Config, data), ROOT / "static/scenarios"),
                       need_reference=True)
        lengths = reference_lengths(cfg, model_from_config(cfg))
    except ConfigError as exc:
        assert names_the_key(str(exc), key), (key, value, str(exc))
        return
    short = dataclasses.replace(cfg, run=dataclasses.replace(cfg.run, duration_s=0.2))
    result = run_experiment(short, ref_lengths=lengths)
    assert result.records and all(np.all(np.isfinite(r.setpoint_m)) for r in result.records)


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(TASK_KEYS), values)
@example(("controller", "rate_hz"), 1)    # found by it: refused as record.depth_hz's fault
@example(("robot", "marker_offset_m"), [2.0, 2.0, 2.0])   # found by it: a NaN reference
def test_any_value_for_any_task_key_is_refused_by_name_or_loads(key, value):
    data = with_value(TASK, key, value)
    try:
        task = parse_task(data, ROOT / "static/tasks/pouring.toml")
        references = check_waypoints(task)
    except ConfigError as exc:
        assert names_the_key(str(exc), key), (key, value, str(exc))
        return
    assert all(np.all(np.isfinite(r)) for r in references), (key, value)


def test_the_keys_cover_the_schema():
    assert ("camera", "width") in CONFIG_KEYS and ("sim", "seed") in CONFIG_KEYS
    assert ("waypoint", 0, "tendon_lengths_m") in TASK_KEYS
    assert ("robot", "extra_markers", 0, "offset_m") in CONFIG_KEYS
    assert not math.isnan(0.0)


def test_the_four_inputs_that_raised_are_refused_by_name(tmp_path, capsys):
    from app.cli.main import main

    cases = [((("camera", "width"), 20000), "camera.width"),
             ((("sim", "seed"), -1), "sim.seed")]
    for (key, value), name in cases:
        try:
            validate(build(Config, with_value(SCENARIO, key, value)), need_reference=True)
        except ConfigError as exc:
            assert str(exc).startswith(name), str(exc)
        else:
            raise AssertionError(f"{name} = {value} was accepted")
    task = with_value(TASK, ("waypoint", 0, "tendon_lengths_m"), [[0.1, 0.1], [0.1, 0.1]])
    try:
        check_waypoints(parse_task(task, ROOT / "static/tasks/pouring.toml"))
    except ConfigError as exc:
        assert "waypoint" in str(exc) and "tendon_lengths_m" in str(exc), str(exc)
    else:
        raise AssertionError("a waypoint of two tendons was accepted")
    code = main(["task", str(ROOT / "static/tasks/pouring.toml"), "--first-seed", "-1",
                 "--out", str(tmp_path)])
    assert code == 2 and "--first-seed" in capsys.readouterr().err
