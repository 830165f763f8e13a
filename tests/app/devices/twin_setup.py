"""What the twin's tests and `make bench-twin` share: the shipped twin, written into a folder of
its own with some of its bench's keys changed."""

import json
import re
import shutil
from pathlib import Path

from app.config import Config, load_config

ROOT = Path(__file__).resolve().parents[3]
TWIN = ROOT / "static/robots/twin_two_sections.toml"
TWIN_THREE = ROOT / "static/robots/twin_three_sections.toml"


def twin_config(folder: Path, duration_s: float = 11.0, twin: Path = TWIN, **keys) -> Config:
    """static/robots/twin_two_sections.toml (or twin) as folder/twin.toml, its calibration
    (and so the bench's state and the driver's turns) beside it; keys: [devices.twin] keys (and
    any other key of the file, by its name) to set."""
    text = twin.read_text()
    calibration = re.search(r'^calibration = "(.*)"', text, flags=re.M).group(1)
    shutil.copy(twin.parent / calibration, folder / calibration)
    for key, value in keys.items():
        line = f"{key} = {json.dumps(value)}"
        text, found = re.subn(rf"^{key} = .*$", line, text, count=1, flags=re.M)
        if not found:
            text = text.replace("[devices.twin]", f"[devices.twin]\n{line}", 1)
    (folder / "twin.toml").write_text(text + f"\n[run]\nduration_s = {duration_s}\n")
    return load_config(folder / "twin.toml", need_reference=True)
