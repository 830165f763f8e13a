"""The house's rules, checked on the source: data flows drivers -> core -> app (core imports
neither app nor drivers, drivers never import app), and inside app a room imports only the rooms
on the floors below it (app/__init__.py lists them). An import across rooms on one floor needs
a reason in a comment on its line or the line above (the word "sideways" and why)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
FLOORS = {"config": 0, "devices": 1, "control": 1, "tasks": 2, "runs": 2, "ui": 3, "cli": 4}
MAX_LINES = 400


def modules(package: str):
    for path in sorted((ROOT / package).rglob("*.py")):
        yield path, ".".join(path.relative_to(ROOT).with_suffix("").parts)


def imports(path: Path):
    """(line number, imported module) of every import in the file, nested ones included."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node.lineno, alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.lineno, node.module


def room(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 2 and parts[0] == "app" else None


@pytest.mark.parametrize("package,forbidden", [("core", ("app", "drivers")),
                                               ("drivers", ("app",))])
def test_data_flows_one_way(package, forbidden):
    bad = [f"{name}:{line} imports {target}" for path, name in modules(package)
           for line, target in imports(path) if target.split(".")[0] in forbidden]
    assert not bad, bad


def test_no_room_of_app_imports_upward_or_sideways_without_a_reason():
    bad = []
    for path, name in modules("app"):
        here = room(name)
        if here is None:
            continue
        lines = path.read_text().splitlines()
        for line, target in imports(path):
            there = room(target) if target.startswith("app.") else None
            if there is None or there == here:
                continue
            if FLOORS[there] > FLOORS[here]:
                bad.append(f"{name}:{line} imports {target}, a floor above")
            elif FLOORS[there] == FLOORS[here]:
                context = " ".join(lines[max(0, line - 2):line])
                if "sideways" not in context:
                    bad.append(f"{name}:{line} imports {target} sideways with no reason given")
    assert not bad, "\n".join(bad)


def test_every_package_says_what_it_holds_and_may_import():
    for init in sorted(p for pkg in ("app", "core", "drivers") for p in (ROOT / pkg).rglob(
            "__init__.py")):
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc, f"{init.relative_to(ROOT)} has no docstring"
        if init.parent != ROOT / "app":
            assert "import" in doc.lower(), f"{init.relative_to(ROOT)}: what may it import?"


def test_app_keeps_at_most_six_modules_at_its_top_and_no_module_is_long():
    top = [p.name for p in (ROOT / "app").glob("*.py")]
    assert len(top) <= 6, top
    long = [f"{p.relative_to(ROOT)}: {n} lines"
            for pkg in ("app", "core", "drivers", "tests") for p in (ROOT / pkg).rglob("*.py")
            if (n := len(p.read_text().splitlines())) > MAX_LINES]
    assert not long, long


def test_no_source_file_is_ignored_by_git():
    """A clean clone must hold every module: a .gitignore pattern once hid app/runs/__init__.py
    and tests/app/runs/conftest.py (and so from ruff), and CI failed on a clone without them."""
    import shutil
    import subprocess

    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("not a git checkout")
    sources = [str(p.relative_to(ROOT)) for d in ("app", "core", "drivers", "tests", "static")
               for p in (ROOT / d).rglob("*")
               if p.suffix in (".py", ".toml", ".md") and "__pycache__" not in p.parts]
    ignored = subprocess.run(["git", "check-ignore", "--no-index", *sources], cwd=ROOT,
                             capture_output=True, text=True).stdout.split()
    assert ignored == [], f"ignored by git, so missing from a clone: {ignored}"
