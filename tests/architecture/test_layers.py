"""The import layers of docs/architecture.md, enforced on the source.

- ``drivers`` imports nothing of ``sim`` or ``rig``; ``sim`` nothing of ``drivers`` or
  ``rig``;
- inside ``rig`` each sub-package imports only from the layers below it (and itself);
- what the runner's and the instruments' commands load when they run: test_startup.py.
"""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
RIG_LAYERS = ("errors", "builtin", "io", "campaign", "config", "store", "run", "analysis",
              "tune", "report", "bench", "commands", "cli")
"""rig's sub-packages (and top modules) from the bottom up."""
BASE = {"rig"}
"""``rig/__init__.py`` (the version) may be imported from anywhere."""


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
            found |= {f"{node.module}.{alias.name}" for alias in node.names}
    return found


def sources(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def rig_layer(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "rig" or len(parts) < 2 or parts[1] not in RIG_LAYERS:
        return None
    return RIG_LAYERS.index(parts[1])


@pytest.mark.parametrize("package,forbidden", [("drivers", ("sim", "rig")),
                                               ("sim", ("drivers", "rig"))])
def test_drivers_and_sim_stand_alone(package, forbidden):
    bad = [(path.relative_to(ROOT).as_posix(), module) for path in sources(package)
           for module in imported_modules(path) if module.split(".")[0] in forbidden]
    assert not bad, f"{package} must not import {forbidden}: {bad}"


def test_every_rig_module_imports_only_downward():
    bad = []
    for path in sources("rig"):
        relative = path.relative_to(ROOT / "rig")
        own = RIG_LAYERS.index(relative.parts[0].removesuffix(".py")) \
            if relative.parts[0].removesuffix(".py") in RIG_LAYERS else None
        if own is None:
            continue  # rig/__init__.py
        for module in imported_modules(path):
            layer = rig_layer(module)
            if layer is not None and layer > own:
                bad.append(f"{relative.as_posix()} imports {module}")
    assert not bad, "imports against the layers " + " < ".join(RIG_LAYERS) + ":\n" + \
        "\n".join(bad)


def test_every_rig_module_sits_in_a_known_layer():
    tops = {p.relative_to(ROOT / "rig").parts[0].removesuffix(".py") for p in sources("rig")}
    assert tops - {"__init__"} <= set(RIG_LAYERS), tops - set(RIG_LAYERS)


def test_the_layer_check_sees_a_wrong_import(tmp_path):
    wrong = tmp_path / "wrong.py"
    wrong.write_text("from rig.report import write_report\nimport sim.colour.datasets\n")
    assert {"rig.report", "rig.report.write_report",
            "sim.colour.datasets"} <= imported_modules(wrong)
    assert rig_layer("rig.report.write") > rig_layer("rig.run.runner")
