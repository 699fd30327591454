"""docs/architecture.md's "may import" table, enforced row by row on the source.

Each row names package folders or modules in its first column and, in its last, the
project packages and outside modules its files may import, each in backticks (plain words
around them explain). Besides those a file may import the standard library, its own
package and the error families (``rig``, ``rig.errors``, ``sim.errors``). A file is judged
by the row with the longest matching path.
"""

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "architecture.md"
ALWAYS = {"rig", "rig.errors", "sim.errors"}


def table_rows(text: str) -> dict[str, set[str]]:
    """{path: allowed names} from the table's rows (a first cell of backticked paths)."""
    rows = {}
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 3 or not cells[0].startswith("`"):
            continue
        allowed = {name.split(" ")[0] for name in re.findall(r"`([^`]+)`", cells[2])}
        for path in re.findall(r"`([^`]+)`", cells[0]):
            rows[path.rstrip("/")] = allowed
    return rows


def imported(path: Path) -> set[str]:
    """Every absolute import of a file, at any depth (a lazy import counts too)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
    return found


def unit(module: str) -> str | None:
    """What a row names for an import (``rig.store``, ``sim.colour``, ``drivers``,
    ``numpy``); None for the standard library."""
    parts = module.split(".")
    if parts[0] in ("rig", "sim"):
        return ".".join(parts[:2])
    if parts[0] in sys.stdlib_module_names or parts[0] == "__future__":
        return None
    return parts[0]


def own(relative: str) -> str:
    parts = Path(relative).with_suffix("").parts
    return ".".join(parts[:2]) if parts[0] in ("rig", "sim") else parts[0]


def row_of(relative: str, rows: dict) -> str | None:
    matches = [r for r in rows if relative == r or relative.startswith(r + "/")]
    return max(matches, key=len) if matches else None


def violations(rows: dict, files: dict[str, set[str]]) -> list[str]:
    """The imports of ``files`` ({relative path: modules}) that their rows do not allow."""
    bad = []
    for relative, modules in sorted(files.items()):
        row = row_of(relative, rows)
        if row is None:
            bad.append(f"{relative}: no row of the table covers it")
            continue
        for module in sorted(modules):
            name = unit(module)
            if name is None or name in ALWAYS or name == own(relative) or name in rows[row]:
                continue
            bad.append(f"{relative} imports {module}: row `{row}` allows "
                       f"{', '.join(sorted(rows[row])) or 'nothing more'}")
    return bad


def test_every_row_of_the_table_holds_for_every_source_file():
    rows = table_rows(DOC.read_text(encoding="utf-8"))
    files = {p.relative_to(ROOT).as_posix(): imported(p) for package in ("rig", "sim", "drivers")
             for p in sorted((ROOT / package).rglob("*.py"))}
    assert len(rows) >= 20
    bad = violations(rows, files)
    assert not bad, f"{DOC.name}'s table and the code disagree:\n" + "\n".join(bad)


def test_the_check_sees_a_wrong_import_and_a_file_without_a_row():
    rows = table_rows("| `sim/colour/` | colorimetry | `numpy`, `colour` (colour-science) |\n"
                      "| `sim/colour/grid.py` | the grid | `numpy` |\n")
    assert rows == {"sim/colour": {"numpy", "colour"}, "sim/colour/grid.py": {"numpy"}}
    files = {"sim/colour/tolerance.py": {"numpy", "colour.difference", "math", "sim.errors"},
             "sim/colour/grid.py": {"colour", "sim.colour.datasets"},
             "sim/colour/x.py": {"pandas", "rig.store.readers"},
             "sim/render/scene.py": {"numpy"}}
    assert violations(rows, files) == [
        "sim/colour/grid.py imports colour: row `sim/colour/grid.py` allows numpy",
        "sim/colour/x.py imports pandas: row `sim/colour` allows colour, numpy",
        "sim/colour/x.py imports rig.store.readers: row `sim/colour` allows colour, numpy",
        "sim/render/scene.py: no row of the table covers it"]
