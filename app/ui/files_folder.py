"""The one folder where the browser may have files written (recordings, task files): a path it
asks for is taken inside [app] files_folder, and one outside is refused."""

from __future__ import annotations

from pathlib import Path

from app.config import ConfigError


def writable_path(files_folder: str, path: str | Path) -> Path:
    """The absolute path for path inside files_folder (relative paths are taken inside it, a
    leading folder of its name is not doubled); ConfigError for one outside."""
    root = Path(files_folder).resolve()
    given = Path(str(path).strip())
    if not given.is_absolute() and given.parts[:1] == (Path(files_folder).name,):
        given = Path(*given.parts[1:]) if len(given.parts) > 1 else Path(".")
    target = (given if given.is_absolute() else root / given).resolve()
    if target != root and root not in target.parents:
        raise ConfigError(f"{path}: files are written only inside {root} "
                          "([app] files_folder)")
    return target
