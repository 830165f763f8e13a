"""What the twin's tests and `make bench-twin` share: the shipped twin, written into a folder of
its own with some of its bench's keys changed."""

import json
import re
import shutil
from pathlib import Path

from app.config import Config, load_config

ROOT = Path(__file__).resolve().parents[3]
TWIN = ROOT / "static/robots/twin_two_sections.toml"


def twin_config(folder: Path, duration_s: float = 14.0, **keys) -> Config:
    """static/robots/twin_two_sections.toml as folder/twin.toml, its calibration (and so the
    bench's state and the driver's turns) beside it; keys: [devices.twin] keys (and the
    actuator's baudrate) to set."""
    shutil.copy(TWIN.parent / "twin_tendons.toml", folder / "twin_tendons.toml")
    text = TWIN.read_text()
    for key, value in keys.items():
        line = f"{key} = {json.dumps(value)}"
        text, found = re.subn(rf"^{key} = .*$", line, text, count=1, flags=re.M)
        if not found:
            text = text.replace("[devices.twin]", f"[devices.twin]\n{line}", 1)
    (folder / "twin.toml").write_text(text + f"\n[run]\nduration_s = {duration_s}\n")
    return load_config(folder / "twin.toml", need_reference=True)
