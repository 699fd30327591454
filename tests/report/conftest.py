"""The report tests' fixtures; the small virtual-lab store (``lab_store``) is in
``tests/conftest.py``, shared with the render tests."""

import pytest


@pytest.fixture(scope="session")
def written_report(lab_store, tmp_path_factory):
    """The report of the test store's grid run: (report.html path, lab_store)."""
    from rig.report import write_report

    path, grid, char = lab_store
    return write_report(path, grid, None, tmp_path_factory.mktemp("report")), lab_store
