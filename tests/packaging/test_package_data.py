"""Every data file under rig/builtin is named by pyproject's package-data, so a wheel ships
it (the example rigs of docs/first-hardware.md included)."""

from __future__ import annotations

import tomllib
from fnmatch import fnmatchcase
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
BUILTIN = ROOT / "rig" / "builtin"


def matches(relative: Path, pattern: str) -> bool:
    """setuptools' glob: ``*`` does not cross a folder, so ``*.toml`` is the top level only."""
    parts = pattern.split("/")
    return len(parts) == len(relative.parts) and all(
        fnmatchcase(part, want) for part, want in zip(relative.parts, parts, strict=True))


def test_every_builtin_data_file_is_package_data():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    patterns = config["tool"]["setuptools"]["package-data"]["rig.builtin"]
    data = [p for p in BUILTIN.rglob("*") if p.is_file() and p.suffix != ".py"
            and "__pycache__" not in p.parts]
    missing = [str(p.relative_to(BUILTIN)) for p in data
               if not any(matches(p.relative_to(BUILTIN), pattern) for pattern in patterns)]
    assert missing == []
    assert not matches(Path("rigs/examples/lab-rtu.toml"), "*.toml")
    assert not matches(Path("rigs/examples/lab-rtu.toml"), "rigs/*.toml")
