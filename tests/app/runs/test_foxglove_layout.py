"""The Foxglove layout (static/foxglove/shapeservo_layout.json): the one the code builds, and
naming only topics and /servo fields that run.mcap has."""

import json
import re
from pathlib import Path

import numpy as np
import pytest

from app.config import load_config
from app.config.robot_model import model_from_config
from app.control.cycle_record import CycleRecord, Mode
from app.runs.foxglove_layout import layout_json
from app.runs.run_mcap import TOPICS, servo_message

pytestmark = pytest.mark.sim_clock

LAYOUT = Path(__file__).resolve().parents[3] / "static/foxglove/shapeservo_layout.json"


def test_the_shipped_layout_is_the_one_the_code_builds():
    assert LAYOUT.read_text() == layout_json() + "\n", (
        "regenerate it: python -m app.runs.foxglove_layout > "
        "static/foxglove/shapeservo_layout.json")


def test_the_layout_names_only_what_run_mcap_writes():
    text = LAYOUT.read_text()
    json.loads(text)
    topics = set(re.findall(r'"(/[a-z/]+)"', text)) | set(re.findall(r'"(/[a-z/]+)\.', text))
    assert topics and topics <= set(TOPICS), topics - set(TOPICS)
    model = model_from_config(load_config(None))
    n = model.sections
    rec = CycleRecord(0.0, 0.0, Mode.RUNNING, None, np.zeros((n, 3)), np.ones(n, bool),
                      np.zeros((n, 3)), np.full((n, 3), 0.1), np.zeros((n, 3)),
                      np.full((n, 3), 0.1), True)
    message = servo_message(rec)
    for path in re.findall(r'"/servo\.([a-z_]+)', text):
        assert path in message, path
