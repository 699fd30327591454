"""The docstring examples of sim.photometry and the examples of docs/photometry.md run."""

import doctest
import importlib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
MODULES = ["sim.photometry", "sim.photometry.interpolation", "sim.photometry.geometry",
           "sim.photometry.table", "sim.photometry.ies", "sim.photometry.ldt",
           "sim.photometry.placement", "sim.photometry.readers"]
FLAGS = doctest.NORMALIZE_WHITESPACE | doctest.ELLIPSIS


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=FLAGS, extraglobs={"np": np})
    assert result.failed == 0
    if name != "sim.photometry.readers":
        assert result.attempted > 0


def test_docs_photometry_md_examples():
    result = doctest.testfile(str(ROOT / "docs" / "photometry.md"), module_relative=False,
                              optionflags=FLAGS,
                              globs={"FIXTURES": ROOT / "fixtures" / "photometry"})
    assert result.failed == 0 and result.attempted >= 5
