import shutil

import pytest

from rig.cli import main
from rig.store.readers import simulated_frame
from rig.store.store import Store

EXPECTED_FILES = {"summary.json", "report.html", "delta-e-distribution.png", "delta-e-grid.png",
                  "delta-e-by-level.png", "chromaticity-xy.png", "reference-drift.png",
                  "swatches-chosen.png", "swatches-worst.png"}


def rig(capsys, *args):
    status = main([str(a) for a in args])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_writes_the_page_the_figures_and_the_summary(lab_store, tmp_path, capsys):
    path, grid, _ = lab_store
    status, out, _ = rig(capsys, "report", "--db", path, "--run", grid, "--out", tmp_path)
    assert status == 0
    assert out.strip() == f"run {grid}: report written to {tmp_path / 'report.html'}"
    assert {p.name for p in tmp_path.iterdir()} == EXPECTED_FILES
    for png in tmp_path.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    page = (tmp_path / "report.html").read_text()
    assert 'id="virtual-banner"' in page and "VIRTUAL LAB" in page
    assert 'id="tolerance-table"' in page
    assert page.count("data:image/png;base64,") == 8 - 1  # every figure but summary's PNGs
    assert "http://" not in page and "https://" not in page  # opens with no network


@pytest.mark.parametrize("args, message", [
    (("--run", 99), "grid run 99: "),
    (("--run", 1), "run 1 (char-small) has no meter readings"),
    (("--run", 2, "--characterization", 2), "run 2: not simulated from run 2 yet"),
])
def test_bad_runs_give_one_line_and_status_2(lab_store, tmp_path, capsys, args, message):
    path, *_ = lab_store
    status, _, err = rig(capsys, "report", "--db", path, *args, "--out", tmp_path)
    assert status == 2
    assert err.count("\n") == 1 and message in err
    assert not (tmp_path / "report.html").exists()


def test_a_grid_never_simulated_or_simulated_twice_needs_a_choice(lab_store, tmp_path, capsys):
    path, grid, char = lab_store
    copy = tmp_path / "copy.sqlite"
    shutil.copy(path, copy)
    with Store(copy) as store:
        other = store.start_run(campaign_name="other", campaign_toml="", rig_toml="",
                                streams=("meter",), virtual=True, plan_steps=0)
        store.finish_run(other, "completed")
        simulated = simulated_frame(store, grid, char)
        store.store_simulated(grid, other, simulated["step_index"],
                              simulated[["X", "Y", "Z"]].to_numpy())
    status, _, err = rig(capsys, "report", "--db", copy, "--run", grid, "--out", tmp_path / "o")
    assert status == 2 and f"simulated from runs {char}, {other}; choose one" in err
    status, _, err = rig(capsys, "report", "--db", copy, "--run", other, "--out", tmp_path / "o")
    assert status == 2 and f"run {other}: not simulated yet; run rig simulate" in err
    status, _, err = rig(capsys, "report", "--db", tmp_path / "none.sqlite", "--run", grid,
                         "--out", tmp_path / "o")
    assert status == 2 and "no such store" in err


# -- the section of renders against photographs (--renders, --photos) -----------------------

def image_folders(report_with_images, tmp_path):
    """A copy of the renders and photos the report_with_images fixture made."""
    page, _ = report_with_images
    made = page.parent.parent
    shutil.copytree(made / "renders", tmp_path / "renders")
    shutil.copytree(made / "photos", tmp_path / "photos")
    return tmp_path / "renders", tmp_path / "photos"


RECORDED_BRIGHTNESS_RATIOS = {"R=100,G=1000,B=100,Y=1000": 0.9751,
                              "R=600,G=1000,B=1000,Y=1000": 0.9028,
                              "R=100,G=100,B=1000,Y=100": 0.6339,
                              "R=100,G=550,B=1000,Y=550": 0.9149}
"""Photo Y / render Y (the median over the region) of the report_with_images fixture's four
patterns: the virtual camera's 3x3 matrix, fitted on the BabelColor chart under D65, misreads
the luminance of narrow-band LED light, most for the blue-heavy pattern. Recorded on
2026-12-21 (commit 20bac83) from that fixture, which is deterministic: the seeded virtual
lab, camera noise seed 1, draft transports. A change of the camera model, the chart fit or
the transport moves them (and should be looked at before this table is updated)."""


def test_the_section_shows_each_pattern_against_its_photograph(report_with_images, capsys,
                                                               tmp_path):
    import json

    (path, grid, _), (renders, photos) = report_with_images[1], image_folders(
        report_with_images, tmp_path)
    status, _, err = rig(capsys, "report", "--db", path, "--run", grid, "--out",
                         tmp_path / "report", "--renders", renders, "--photos", photos)
    assert status == 0, err
    found = json.loads((tmp_path / "report" / "summary.json").read_text())["image_comparisons"]
    assert found["renders_virtual"] and found["photos_virtual"]
    assert [r["roles"][0] for r in found["shown"]] == ["study", "study", "worst ΔE*ab",
                                                       "best ΔE*ab"]
    ratios = {row["pattern"]: row["comparison"]["brightness_ratio"] for row in found["shown"]}
    assert ratios == pytest.approx(RECORDED_BRIGHTNESS_RATIOS, abs=0.01)
    page = (tmp_path / "report" / "report.html").read_text()
    assert "the photographs from the virtual camera" in page and "VIRTUAL photograph" in page
    # without photographs: the renders alone
    status, _, err = rig(capsys, "report", "--db", path, "--run", grid, "--out",
                         tmp_path / "alone", "--renders", renders)
    assert status == 0, err
    found = json.loads((tmp_path / "alone" / "summary.json").read_text())["image_comparisons"]
    assert all(r["comparison"] is None for r in found["shown"])
    assert not found["photos_virtual"]


def test_bad_image_folders_are_one_line_and_status_2(report_with_images, capsys, tmp_path):
    import json

    (path, grid, _), (renders, photos) = report_with_images[1], image_folders(
        report_with_images, tmp_path)

    def report(*extra):
        status, _, err = rig(capsys, "report", "--db", path, "--run", grid, "--out",
                             tmp_path / "out", *extra)
        assert status == 2 and err.count("\n") == 1 and "Traceback" not in err, err
        return err

    assert "--photos goes with --renders" in report("--photos", photos)
    assert "--camera leica:" in report("--renders", renders, "--camera", "leica")
    assert "cannot read index.json" in report("--renders", photos)
    index = json.loads((renders / "index.json").read_text())
    first = index["images"][0]["png"]
    (renders / first).unlink()
    assert f"cannot read {first}, listed in its index.json" in report("--renders", renders)
    del index["images"][0]["png"]
    (renders / "index.json").write_text(json.dumps(index))
    assert "image 1 has no 'pattern' and 'png'" in report("--renders", renders)
    index["grid_run"] = 99
    index["images"] = index["images"][1:]
    (renders / "index.json").write_text(json.dumps(index))
    assert "rendered from grid run 99, but the report is of grid run" in report(
        "--renders", renders)
