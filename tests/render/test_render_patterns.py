"""``rig render SCENE --db --run --characterization --out DIR [--patterns | --all]``
(issue 11, item 3): images of a grid run's patterns from the per-channel transport."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from rig.io.photos import read_xyz_exr

SCENE = Path(__file__).resolve().parents[2] / "fixtures" / "scenes" / "virtual-lab-room.toml"


@pytest.fixture(scope="module")
def cache(transport_cache):
    return transport_cache  # the session's (tests/conftest.py)


def render_run(rig, lab_store, cache, out, *extra):
    path, grid, char = lab_store
    return rig("render", SCENE, "--db", path, "--run", grid, "--characterization", char,
               "--out", out, "--quality", "draft", "--cache", cache, *extra)


def test_the_default_selection_is_the_study_pair_and_the_worst_and_best(rig, lab_store, cache,
                                                                       tmp_path):
    status, out, err = render_run(rig, lab_store, cache, tmp_path)
    assert status == 0, err
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["virtual"] is True and "VIRTUAL" in index["label"]
    roles = [e["roles"] for e in index["images"]]
    patterns = [e["pattern"] for e in index["images"]]
    assert patterns[:2] == ["R=100,G=1000,B=100,Y=1000", "R=600,G=1000,B=1000,Y=1000"]
    assert roles[:2] == [["study"], ["study"]]
    assert ["worst ΔE*ab"] in roles and ["best ΔE*ab"] in roles
    worst = next(e for e in index["images"] if e["roles"] == ["worst ΔE*ab"])
    best = next(e for e in index["images"] if e["roles"] == ["best ΔE*ab"])
    assert worst["delta_e_1976"] > best["delta_e_1976"]
    # the study's second pattern is not on this small grid (100, 550, 1000): no ΔE
    assert index["images"][1]["delta_e_1976"] is None and index["images"][1]["steps"] == []
    for entry in index["images"]:
        png = Image.open(tmp_path / entry["png"])
        assert png.size == (256, 192) and "VIRTUAL" in png.text["simulated"]
        assert png.text["pattern"] == entry["pattern"]
        XYZ, header, _ = read_xyz_exr(tmp_path / entry["exr"])
        assert XYZ.shape == (192, 256, 3) and float(XYZ[..., 1].mean()) == pytest.approx(
            entry["mean_Y_cd_m2"], rel=1e-6)
    assert "images" in err and "/s" in err and "ETA" in err  # the progress line
    assert (tmp_path / "index.csv").read_text().splitlines()[0].startswith("pattern,R,G,B,Y")


def test_the_index_reads_back_and_a_damaged_one_is_named(rig, lab_store, cache, tmp_path):
    """One reader serves rig photograph --index and rig report --renders."""
    from rig.analysis.pattern_images import read_index
    from rig.errors import InputError

    status, _, err = render_run(rig, lab_store, cache, tmp_path)
    assert status == 0, err
    path = tmp_path / "index.json"
    index = read_index(path, "--index")
    assert index == json.loads(path.read_text()) and len(index["images"]) == 4
    damaged = json.loads(path.read_text())
    damaged["images"][2]["G"] = 550.5
    path.write_text(json.dumps(damaged))
    with pytest.raises(InputError, match=r"--index .*index.json: image 3 has no 'pattern' and "
                                         r"'png' and whole levels R, G, B, Y"):
        read_index(path, "--index")
    path.write_text("{")
    with pytest.raises(InputError, match="not the index.json of rig render --run"):
        read_index(path, "--renders")
    with pytest.raises(InputError, match=r"cannot read missing.json \(.*\); see"):
        read_index(tmp_path / "missing.json", "--renders", hint="; see")


def test_a_pattern_of_the_run_is_the_single_pattern_render(rig, lab_store, cache, tmp_path):
    """The basis images of the run's render agree with the 1 nm render of one pattern."""
    path, _, char = lab_store
    status, _, err = render_run(rig, lab_store, cache, tmp_path / "run",
                                "--patterns", "R=1000,G=550,B=100,Y=550")
    assert status == 0, err
    status, _, err = rig("render", SCENE, "--db", path, "--characterization", char,
                         "--pattern", "R=1000,G=550,B=100,Y=550", "--out", tmp_path / "one.png",
                         "--xyz", tmp_path / "one.exr", "--quality", "draft", "--cache", cache)
    assert status == 0, err
    ours, _, _ = read_xyz_exr(tmp_path / "run" / "R1000_G0550_B0100_Y0550.exr")
    theirs, _, _ = read_xyz_exr(tmp_path / "one.exr")
    assert np.abs(ours - theirs).max() <= 1e-5 * theirs.max()


def test_all_patterns_and_a_mixed_selection(rig, lab_store, cache, tmp_path):
    status, _, err = render_run(rig, lab_store, cache, tmp_path / "all", "--all")
    assert status == 0, err
    index = json.loads((tmp_path / "all" / "index.json").read_text())
    assert index["written"] == index["planned"] == 81
    assert len(list((tmp_path / "all").glob("*.png"))) == 81
    assert not list((tmp_path / "all").glob("*.exr"))  # --all writes PNGs only
    status, _, err = render_run(rig, lab_store, cache, tmp_path / "some", "--patterns",
                                "worst:3;R=100,G=100,B=100,Y=100", "--patterns", "best")
    assert status == 0, err
    index = json.loads((tmp_path / "some" / "index.json").read_text())
    assert [e["roles"] for e in index["images"]].count(["worst 3 ΔE*ab"]) >= 2
    assert len(index["images"]) in (4, 5)  # a worst may also be the named one


@pytest.mark.parametrize("extra, message", [
    (("--patterns", "worst:0"), "expected worst:N with N a whole number >= 1"),
    (("--patterns", "brightest"), "--patterns 'brightest': not a selection; expected 'default'"),
    (("--patterns", "R=5000"), "outside the characterised"),
    (("--all", "--patterns", "study"), "give --patterns or --all, not both"),
    (("--xyz", "x.exr"), "--xyz does not go with --run"),
    (("--white", "pattern"), "--white pattern does not go with --run"),
    (("--distance-m", "5"), "--distance-m does not go with --run"),
    (("--patterns", "study:3"), "only worst and best take a count"),
])
def test_bad_selections_are_one_line_and_status_2(rig, lab_store, cache, tmp_path, extra,
                                                   message):
    status, _, err = render_run(rig, lab_store, cache, tmp_path, *extra)
    assert status == 2 and err.count("\n") == 1 and message in err, err


def test_patterns_without_a_run_are_refused(rig, tmp_path):
    status, _, err = rig("render", SCENE, "--patterns", "study", "--out", tmp_path / "x.png")
    assert status == 2 and "--patterns and --all go with --run GRID_RUN" in err


def test_a_scene_without_the_characterised_luminaire_is_refused(rig, lab_store, cache, tmp_path):
    """Every pattern would give the same image: refused before anything is written."""
    text = SCENE.read_text().replace('spectrum = "channels"', 'spectrum = "D65"')
    scene = SCENE.parent / "tmp-fixed-spectrum.toml"  # beside the mesh it names
    try:
        scene.write_text(text)
        path, grid, char = lab_store
        status, _, err = rig("render", scene, "--db", path, "--run", grid, "--characterization",
                             char, "--out", tmp_path / "out", "--quality", "draft", "--cache",
                             cache)
    finally:
        scene.unlink()
    assert status == 2 and 'no luminaire with spectrum = "channels"' in err, err
    assert not (tmp_path / "out").exists()


class InterruptedSynthesis:
    """Images of a constant colour; Ctrl-C arrives at the third batch."""

    def __init__(self):
        self.batches = 0

    def images(self, levels):
        self.batches += 1
        if self.batches == 3:
            raise KeyboardInterrupt
        return np.ones((len(levels), 4, 5, 3), np.float32) * levels[:, :1, None, None] / 10


def test_ctrl_c_keeps_the_index_of_what_was_written(tmp_path):
    from rig.analysis.pattern_images import BATCH, Chosen, write_pattern_images

    chosen = [Chosen((level, 0, 0, 0), ["named"]) for level in range(1, 5 * BATCH + 1)]
    with pytest.raises(KeyboardInterrupt):
        write_pattern_images(InterruptedSynthesis(), chosen, tmp_path, exposure=1.0,
                             metadata={"scene": "test"}, exr=False, progress=None)
    index = json.loads((tmp_path / "index.json").read_text())
    # images made but still queued for writing are dropped, not waited for
    assert index["planned"] == 5 * BATCH and index["written"] <= 2 * BATCH
    listed = {e["png"] for e in index["images"]}
    assert listed == {p.name for p in tmp_path.glob("*.png")}  # the index is the folder
    assert len((tmp_path / "index.csv").read_text().splitlines()) == 1 + index["written"]
