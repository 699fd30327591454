"""The report tests' fixtures; the small virtual-lab store (``lab_store``) is in
``tests/conftest.py``, shared with the render tests."""

import pytest


@pytest.fixture(scope="session")
def written_report(lab_store, tmp_path_factory):
    """The report of the test store's grid run: (report.html path, lab_store)."""
    from rig.report import write_report

    path, grid, char = lab_store
    return write_report(path, grid, None, tmp_path_factory.mktemp("report")), lab_store


@pytest.fixture(scope="session")
def report_with_images(lab_store, transport_cache, tmp_path_factory):
    """The report with its section of renders against photographs: the test store's default
    selection rendered and photographed (draft quality). (report.html path, lab_store)."""
    from pathlib import Path

    from rig.cli import main
    from rig.report import write_report
    from rig.report.comparisons import ImageSources

    path, grid, char = lab_store
    scene = Path(__file__).resolve().parents[2] / "fixtures" / "scenes" / "virtual-lab-room.toml"
    folder = tmp_path_factory.mktemp("report-images")
    renders, photos = folder / "renders", folder / "photos"
    assert main(["render", str(scene), "--db", str(path), "--run", str(grid),
                 "--characterization", str(char), "--out", str(renders), "--quality", "draft",
                 "--cache", str(transport_cache)]) == 0
    assert main(["photograph", str(scene), "--index", str(renders / "index.json"), "--out",
                 str(photos), "--quality", "draft", "--cache", str(transport_cache)]) == 0
    page = write_report(path, grid, char, folder / "report", ImageSources(renders, photos))
    return page, lab_store
