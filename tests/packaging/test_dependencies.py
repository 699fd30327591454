"""Every declared dependency is used, and what the code needs is declared."""

import ast
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
IMPORT_NAMES = {"colour-science": "colour", "pyserial": "serial", "OpenEXR": "OpenEXR",
                "pillow": "PIL",
                "psycopg[binary]": "psycopg", "eulumdat-py": "pyldt"}
INDIRECT = {"pyarrow": "pandas' parquet writer, used by rig.store.export"}
"""Dependencies used through another package, each with where."""


def _name(requirement: str) -> str:
    return requirement.split(">")[0].split("=")[0].split("<")[0].strip()


def declared() -> list[str]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    names = [_name(d) for d in project["dependencies"]]
    return names


def optional() -> list[str]:
    """The extras' packages (``peers``: what ``make bench-peers`` installs for rig.bench.peers,
    which imports them only when it runs)."""
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    return [_name(d) for group, names in extras.items() if group != "test" for d in names]


def imported() -> set[str]:
    found = set()
    for package in ("rig", "sim", "drivers"):
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Import):
                    found |= {a.name.split(".")[0] for a in node.names}
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    found.add(node.module.split(".")[0])
    return found


def test_every_dependency_is_imported_or_its_indirect_use_is_named():
    names = imported()
    unused = [d for d in declared()
              if IMPORT_NAMES.get(d, d) not in names and d not in INDIRECT]
    assert not unused, f"declared but never imported: {unused}"


def test_the_sources_import_no_undeclared_third_party_package():
    import sys

    allowed = ({IMPORT_NAMES.get(d, d) for d in declared() + optional()}
               | {"rig", "sim", "drivers"})
    third_party = {n for n in imported() if n not in sys.stdlib_module_names}
    assert third_party <= allowed, third_party - allowed


def test_every_extras_package_is_named_with_its_extra_for_the_one_line_error():
    """rig.errors.EXTRAS (the message 'this needs the [EXTRA] extra') matches pyproject.toml:
    each package of render, photos and postgres, under its own extra."""
    from rig.errors import EXTRAS

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"][
        "optional-dependencies"]
    named = {IMPORT_NAMES.get(_name(d), _name(d)): extra
             for extra in ("render", "photos", "postgres") for d in extras[extra]}
    assert named == EXTRAS
    assert extras["all"] == ["spectral-rig[render,photos,postgres]"]
    assert "spectral-rig[all]" in extras["test"]
