"""One implementation of CIELAB, ΔE and u'v' for the whole project: ``sim.colour.difference``.

Relative ΔE*ab was once written twice (``rig tune`` with D65 fixed, ignoring ``--white``) and
image ΔE00 four times with four white rules. These checks read every module's syntax tree
and fail when a second implementation appears:

- no module but the home calls colour-science's CIELAB, ΔE or u'v' itself;
- the home's building blocks (``XYZ_to_Lab``, ``delta_E``) are imported only where a
  module needs the Lab values themselves (the listed ones); everyone else uses
  ``relative_delta_E``, ``delta_E_XYZ``, ``image_delta_E00`` or ``compare_XYZ``;
- no function outside the home computes CIELAB by hand (116 with a cube root) or is
  named as a Lab function.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
HOME = "sim/colour/difference.py"
PACKAGES = ("sim", "rig", "drivers")
COLOUR_SCIENCE_FORBIDDEN = {"XYZ_to_Lab", "Lab_to_XYZ", "delta_E", "XYZ_to_Luv", "Luv_to_uv",
                            "xy_to_Luv_uv", "XYZ_to_CIELab", "difference"}
REFERENCE_EXEMPT = {("rig/bench/colour.py", "reference_loop")}
"""The benchmark's reference is colour-science called directly, on purpose: what the
project's path is measured against."""
BUILDING_BLOCK_USERS = {"sim/colour/comparison.py", "rig/commands/colour.py",
                        "rig/bench/colour.py"}
"""Modules that need Lab values themselves: the comparison (it keeps each pattern's Lab),
``rig colour`` (it prints L*, a*, b*), the benchmark (its error column)."""
LAB_NAME = re.compile(r"(^|_)Lab(_|$)")
"""CIELAB by name, case-sensitive (the virtual lab's functions are ``lab_...``)."""


@functools.cache
def modules() -> tuple:
    """(path, syntax tree) of every module of the packages but the home, parsed once."""
    out = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            relative = path.relative_to(ROOT).as_posix()
            if relative != HOME:
                out.append((relative, ast.parse(path.read_text(), relative)))
    return tuple(out)


def enclosing_functions(tree):
    """(function name or '<module>', node) for every node."""
    stack = [("<module>", tree)]
    while stack:
        name, node = stack.pop()
        for child in ast.iter_child_nodes(node):
            inner = child.name if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef) \
                else name
            yield inner, child
            stack.append((inner, child))


def colour_science_calls(tree) -> list[tuple[str, str, int]]:
    """(function, colour-science name, line) of each use of a forbidden colour-science
    name: ``colour.X``, ``colour.sub.X`` or ``from colour... import X``."""
    found = []
    for function, node in enclosing_functions(tree):
        if isinstance(node, ast.Attribute) and node.attr in COLOUR_SCIENCE_FORBIDDEN:
            base = node.value
            while isinstance(base, ast.Attribute):
                base = base.value
            if isinstance(base, ast.Name) and base.id == "colour":
                found.append((function, node.attr, node.lineno))
        if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "colour":
            found += [(function, a.name, node.lineno) for a in node.names
                      if a.name in COLOUR_SCIENCE_FORBIDDEN or node.module == "colour.difference"]
    return found


def building_block_imports(tree) -> list[str]:
    return [a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
            and node.module == "sim.colour.difference" for a in node.names
            if a.name in ("XYZ_to_Lab", "delta_E")]


def hand_made_Lab(tree) -> list[tuple[str, int]]:
    """Functions holding the constant 116 and a cube root (``np.cbrt``, ``** (1 / 3)``)."""
    out = []
    for node in ast.walk(tree):
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            continue
        inner = list(ast.walk(node))
        has_116 = any(isinstance(n, ast.Constant) and n.value == 116 for n in inner)
        cube_root = any(isinstance(n, ast.Attribute) and n.attr == "cbrt" for n in inner) or any(
            isinstance(n, ast.BinOp) and isinstance(n.op, ast.Pow) and ast.unparse(n.right)
            in ("1 / 3", "(1 / 3)", "1.0 / 3.0", "0.3333333333333333") for n in inner)
        if has_116 and cube_root:
            out.append((node.name, node.lineno))
    return out


def test_no_module_but_the_home_calls_colour_science_Lab_delta_E_or_uv():
    found = [f"{path}:{line} {function}() uses colour's {name}"
             for path, tree in modules()
             for function, name, line in colour_science_calls(tree)
             if (path, function) not in REFERENCE_EXEMPT]
    assert found == []


def test_the_building_blocks_are_imported_only_where_Lab_itself_is_needed():
    found = {path: names for path, tree in modules()
             if (names := building_block_imports(tree)) and path not in BUILDING_BLOCK_USERS}
    assert found == {}


def test_no_function_outside_the_home_computes_or_names_CIELAB():
    made = [f"{path}:{line} {name}()" for path, tree in modules()
            for name, line in hand_made_Lab(tree)]
    named = [f"{path}:{node.lineno} {node.name}()" for path, tree in modules()
             for node in ast.walk(tree)
             if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
             and LAB_NAME.search(node.name)]
    assert made == [] and named == []


@pytest.mark.parametrize("source, expected", [
    ("import colour\ndef f(x):\n    return colour.XYZ_to_Lab(x)\n", [("f", "XYZ_to_Lab", 3)]),
    ("import colour\ndef g(a, b):\n    return colour.difference.delta_E_CIE1976(a, b)\n",
     [("g", "difference", 3)]),
    ("from colour import delta_E\n", [("<module>", "delta_E", 1)]),
    ("import colour\ndef h(x):\n    return colour.XYZ_to_xy(x)\n", []),
])
def test_the_check_sees_a_second_implementation(source, expected):
    """The checks above cannot pass vacuously: each form of a copy is caught."""
    assert colour_science_calls(ast.parse(source)) == expected


def test_the_check_sees_a_hand_made_Lab():
    source = ("import numpy as np\ndef my_Lab(XYZ):\n    f = np.cbrt(XYZ / 100)\n"
              "    return 116 * f[..., 1] - 16\n")
    tree = ast.parse(source)
    assert hand_made_Lab(tree) == [("my_Lab", 2)]
    assert LAB_NAME.search("my_Lab") and not LAB_NAME.search("lab_axis")
    assert building_block_imports(ast.parse(
        "from sim.colour.difference import XYZ_to_Lab, delta_uv\n")) == ["XYZ_to_Lab"]


def test_relative_delta_E_illuminance_error_and_delta_uv_against_colour_science():
    """A pattern 30 % too dark: ΔE*ab 0 (relative), illuminance error -30 %, Δu'v' 0; a
    shifted chromaticity: Δu'v' as colour-science's u'v' give it, ΔE*ab as its Lab gives it
    against the chosen white (so ``white`` is honoured)."""
    import colour

    from sim.colour.comparison import compare_XYZ, summarise
    from sim.colour.difference import delta_uv, illuminance_error, relative_delta_E

    reference = np.array([[41.24, 35.0, 30.1], [20.0, 21.0, 25.0]])
    darker = 0.7 * reference
    shifted = np.array([[44.0, 35.0, 28.0], [18.0, 21.0, 27.0]])
    assert relative_delta_E(darker, reference) == pytest.approx([0, 0], abs=1e-12)
    assert illuminance_error(darker, reference) == pytest.approx([-0.3, -0.3], abs=1e-12)
    assert delta_uv(darker, reference) == pytest.approx([0, 0], abs=1e-15)
    uv = [colour.xy_to_Luv_uv(colour.XYZ_to_xy(x)) for x in (shifted, reference)]
    assert delta_uv(shifted, reference) == pytest.approx(np.linalg.norm(uv[0] - uv[1], axis=-1),
                                                          rel=1e-12)
    for white in ("D65", "D50", "A"):
        xy = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"][white]
        expected = colour.delta_E(colour.XYZ_to_Lab(shifted / shifted[:, 1:2], xy),
                                  colour.XYZ_to_Lab(reference / reference[:, 1:2], xy),
                                  method="CIE 1976")
        assert relative_delta_E(shifted, reference, white) == pytest.approx(expected, rel=1e-12)
    summary = summarise(compare_XYZ(np.vstack([darker, shifted]), np.vstack([reference] * 2)))
    assert summary["illuminance_error_percent"]["min"] == pytest.approx(-30.0, abs=1e-9)
    assert summary["illuminance_error_percent"]["max"] == pytest.approx(0.0, abs=1e-9)
    first = summary["classes"][0]  # the two darker patterns: ΔE*ab 0, indiscernible
    assert first["count"] == 2
    assert first["illuminance_error_percent"]["mean"] == pytest.approx(-30.0, abs=1e-9)
    assert first["delta_uv"]["max"] == pytest.approx(0.0, abs=1e-15)


def test_image_delta_E00_takes_its_white_rule_as_an_argument():
    import colour

    from sim.colour.difference import PercentileWhite, image_delta_E00

    rng = np.random.default_rng(3)
    reference = rng.uniform(1, 50, (200, 3))
    image = reference * rng.uniform(0.9, 1.1, (200, 3))
    Y_n = float(np.percentile(reference[:, 1], 99))
    xy = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"]
    expected = colour.delta_E(colour.XYZ_to_Lab(image / Y_n, xy),
                              colour.XYZ_to_Lab(reference / Y_n, xy), method="CIE 2000")
    np.testing.assert_allclose(image_delta_E00(image, reference, PercentileWhite(99.0)),
                               expected, rtol=1e-12)
    np.testing.assert_allclose(image_delta_E00(image, reference, Y_n), expected, rtol=1e-12)
    assert not np.allclose(image_delta_E00(image, reference, 2 * Y_n), expected, rtol=1e-3)
