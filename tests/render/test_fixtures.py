"""Fixtures (issue 23): scene luminaires naming the rig luminaire they are, each at its own
levels, all solved as right-hand sides of one transport; FixtureSynthesis."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from rig.errors import InputError
from sim.colour.datasets import illuminant_on
from sim.errors import RenderError, SceneError
from sim.instruments.channel_model import ChannelModel
from sim.instruments.luminaire import DEFAULT_LUMINAIRE
from sim.render import SolvedTransport, solve_transport, transport_settings
from sim.render.cache_key import transport_key
from sim.render.lights import components_of
from sim.render.radiosity import solve_field, solve_fields
from sim.render.scene import Emission, PointLuminaire
from sim.synthesis.channels import ChannelSynthesis, FixtureSynthesis

from .scenes import cornell_box, fixture_room

P = np.array([600, 1000, 300, 800])
Q = np.array([0, 250, 600, 40])
DARK = np.zeros(4, np.int64)


@pytest.fixture(scope="module")
def model() -> ChannelModel:
    return ChannelModel(DEFAULT_LUMINAIRE.characterisation(np.arange(0, 1001)))


@pytest.fixture(scope="module")
def other_model() -> ChannelModel:
    """Another characterisation: the synthetic luminaire's spectra, 20 % brighter and
    without its blue channel above level 700."""
    table = DEFAULT_LUMINAIRE.characterisation(np.arange(0, 1001)) * 1.2
    table[2, 701:] = np.nan
    return ChannelModel(table)


@pytest.fixture(scope="module")
def two():
    return solve_transport(fixture_room(("A", "B")), transport_settings("draft"))


# -- the scene --------------------------------------------------------------------------------
def scene_text(luminaires: str) -> str:
    return f"""
[scene]
name = "t"
[materials.white]
reflectance = 0.5
[[surfaces]]
shape = "quad"
corners = [[0, 0, 0], [1, 0, 0], [1, 0, 1], [0, 0, 1]]
material = "white"
{luminaires}
"""


def lamp(extra: str, spectrum='"channels"', x=0) -> str:
    return (f'[[luminaires]]\nkind = "point"\nposition = [{x}, 1, 0]\nspectrum = {spectrum}\n'
            f"intensity_cd = 10\n{extra}\n")


def test_a_scene_names_its_fixtures_in_first_appearance_order(tmp_path):
    from rig.config.scenes import load_scene

    path = tmp_path / "s.toml"
    path.write_text(scene_text(lamp('fixture = "L3"') + lamp("", x=1)
                               + lamp('fixture = "L1"', x=2) + lamp('fixture = "L3"', x=3)
                               + lamp("", spectrum='"D65"', x=4)))
    scene = load_scene(path)
    assert scene.fixtures() == ("L3", None, "L1")
    assert [lum.emission.fixture for lum in scene.luminaires] == ["L3", None, "L1", "L3", None]
    components = components_of(scene)
    # one component per fixture (L3's two heads together), the fixed spectrum its own
    assert [(c.fixture, c.luminaires) for c in components] == [
        ("L3", (0, 3)), (None, (1,)), ("L1", (2,)), (None, (4,))]
    assert [c.key.split(":")[0] for c in components[:3]] == [
        "channels[L3]", "channels", "channels[L1]"]
    assert load_scene(tmp_path / "s.toml").fixtures() == scene.fixtures()


@pytest.mark.parametrize("luminaire, message", [
    (lamp('fixture = "L1"', spectrum='"D65"'), r"key 'luminaires\[0\].fixture': only allowed "
                                               r"with spectrum = \"channels\""),
    (lamp("fixture = 3"), r"key 'luminaires\[0\].fixture': 3 is not allowed; expected the "
                          "name of a rig luminaire"),
    (lamp('fixture = ""'), r"key 'luminaires\[0\].fixture': '' is not allowed"),
    (lamp('fixture = " L1"'), r"key 'luminaires\[0\].fixture': ' L1' is not allowed"),
    (lamp('fixture = ["L1"]'), r"key 'luminaires\[0\].fixture': \['L1'\] is not allowed"),
])
def test_a_bad_fixture_is_one_line_naming_file_and_key(tmp_path, luminaire, message):
    from rig.config.scenes import load_scene

    path = tmp_path / "s.toml"
    path.write_text(scene_text(luminaire))
    with pytest.raises(InputError, match=message) as caught:
        load_scene(path)
    assert str(caught.value).startswith(str(path)) and "\n" not in str(caught.value)


def test_the_scene_model_refuses_a_fixture_on_a_fixed_spectrum():
    with pytest.raises(SceneError, match="only a \"channels\" luminaire names a fixture"):
        Emission(illuminant_on("D65"), fixture="L1")
    with pytest.raises(SceneError, match="expected a non-empty name"):
        Emission("channels", fixture="")


# -- the transport ----------------------------------------------------------------------------
def test_the_key_covers_the_fixtures():
    settings = transport_settings("draft")
    keep = np.ones(settings.band_count, bool)
    keys = {names: transport_key(fixture_room(names), settings, keep)
            for names in (("A", "B"), ("A", "C"), ("A", None), ("B", "A"), ("A", "B"))}
    assert len(set(keys.values())) == 4


def test_the_fixtures_are_right_hand_sides_of_one_solve(two):
    assert two.fixtures == ("A", "B")
    assert [c.fixture for c in two.components] == ["A", "B"]
    assert len(two.stats["iterations"]) == 2


def test_solve_fields_gives_each_column_what_its_own_solve_gives():
    """All components in one Jacobi iteration, each leaving at its own stop: bit for bit
    the field each would have alone, though they stop at different bounces."""
    from scipy import sparse

    rng = np.random.default_rng(4)
    P = 60
    F = sparse.random(P, P, density=0.3, random_state=5, format="csr")
    F = sparse.csr_matrix(F.multiply(0.9 / np.maximum(F.sum(axis=1), 1e-9)))
    rho = rng.uniform(0.1, 0.8, (P, 5))
    areas = rng.uniform(0.5, 2.0, P)
    E = rng.uniform(0.0, 1.0, (P, 3)) * np.array([1.0, 1e-3, 30.0])
    E[:, 1] *= rng.uniform(0, 1, P) > 0.7  # a sparse right-hand side: fewer bounces
    together = solve_fields(F.astype(np.float32), E, rho, areas, 1e-5)
    alone = [solve_field(F.astype(np.float32), E[:, k], rho, areas, 1e-5) for k in range(3)]
    for a, b in zip(together, alone, strict=True):
        np.testing.assert_array_equal(a.B, b.B)
        assert a.iterations == b.iterations and a.tail_fraction == b.tail_fraction
        np.testing.assert_array_equal(a.E_total, b.E_total)


def test_each_fixture_is_what_a_scene_of_its_luminaire_alone_gives(two, model):
    """A's light in the two-fixture room equals the room lit by A alone, solved with the
    same seed. The tolerance is float rounding (1e-9 relative): both solves trace the same
    rays (the downlights are point sources, not geometry, so the patches, their form
    factors and every random draw are the same; a point source's direct light has no
    random draw), and a component leaves the shared Jacobi iteration at the bounce its own
    solve stops at. An area luminaire would differ (its quad occludes): then only to the
    transport's noise."""
    settings = transport_settings("draft")
    synthesis = FixtureSynthesis(two, {"A": model, "B": model})
    for name, levels, index in (("A", P, 0), ("B", Q, 1)):
        alone = solve_transport(fixture_room((name,), places=(index,)), settings)
        S = model.pattern_spectra(levels)[0]
        spectra = [S * 0.0, S * 0.0]
        spectra[index] = S
        np.testing.assert_allclose(two.sensor_XYZ(spectra), alone.sensor_XYZ([S]),
                                   rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(two.image_XYZ(spectra), alone.image_XYZ([S]),
                                   rtol=1e-6, atol=1e-9)
        # and the synthesis of the fixture's net light is that scene's, net of its dark
        net = synthesis.sensor_XYZ({name: levels})[0] - synthesis.dark_sensor_XYZ()
        ref = ChannelSynthesis(alone, model)
        np.testing.assert_allclose(net, ref.sensor_XYZ(levels)[0] - ref.sensor_XYZ(DARK)[0],
                                   rtol=1e-9, atol=1e-9)


def test_the_transport_is_linear_in_the_fixtures_levels(two, model, other_model):
    """A at P with B dark, plus A dark with B at Q, equals both (less one dark): sensors,
    images and the image from the 1 nm spectra."""
    synthesis = FixtureSynthesis(two, {"A": model, "B": other_model})
    both = {"A": P, "B": Q}
    a, b, dark = {"A": P}, {"B": Q}, {"A": DARK, "B": DARK}
    sensors = synthesis.sensor_XYZ(both)[0]
    np.testing.assert_allclose(
        synthesis.sensor_XYZ(a)[0] + synthesis.sensor_XYZ(b)[0] - synthesis.sensor_XYZ(dark)[0],
        sensors, rtol=1e-10)
    np.testing.assert_allclose(sensors, two.sensor_XYZ(synthesis.spectra(both)), rtol=1e-9)
    image = synthesis.image(both)
    assert image.dtype == np.float32 and image.shape == (24, 32, 3)
    scale = np.abs(image).max()
    np.testing.assert_allclose(synthesis.image(a) + synthesis.image(b) - synthesis.image({}),
                               image, atol=2e-6 * scale)
    exact = synthesis.image_XYZ_exact(both)
    np.testing.assert_allclose(image, exact, atol=1e-5 * np.abs(exact).max())
    # several settings at once: (N, C) per fixture, a (C,) row standing for all N
    many = synthesis.images({"A": np.stack([P, DARK, Q]), "B": Q})
    for row, levels in enumerate((P, DARK, Q)):
        np.testing.assert_allclose(many[row], synthesis.image({"A": levels, "B": Q}),
                                   atol=1e-6 * scale)
    np.testing.assert_allclose(synthesis.sensor_XYZ({"A": np.stack([P, DARK]), "B": Q}),
                               np.concatenate([synthesis.sensor_XYZ(both),
                                               synthesis.sensor_XYZ({"B": Q})]), rtol=1e-12)


def test_a_channels_net_gain_and_the_dark(two, model, other_model):
    synthesis = FixtureSynthesis(two, {"A": model, "B": other_model})
    levels = np.array([0, 1, 350, 700])
    dark = synthesis.dark_sensor_XYZ()
    assert dark.shape == (len(two.sensor_names), 3)
    np.testing.assert_array_equal(dark, synthesis.sensor_XYZ({})[0])
    gain = synthesis.channel_sensor_XYZ("B", 2, levels)
    by_name = synthesis.channel_sensor_XYZ("B", "B", levels)
    np.testing.assert_array_equal(gain, by_name)
    rows = np.zeros((4, 4), np.int64)
    rows[:, 2] = levels
    np.testing.assert_allclose(gain, synthesis.sensor_XYZ({"B": rows}) - dark, rtol=1e-9,
                               atol=1e-9)
    assert np.all(gain[0] == 0) and np.all(np.diff(gain[:, :, 1], axis=0) > 0)


def test_one_fixture_is_channel_synthesis_bit_for_bit(model):
    """The shared pattern (fixture None) and a single named fixture beside a fixed spectrum:
    sensors, basis and its weights equal ChannelSynthesis's exactly, images to 2e-6 of
    their largest value (formed from the fragments)."""
    lamp = PointLuminaire("d65", [-1.5, 2.5, 2.0], Emission(illuminant_on("D65") * 1e-3))
    for solved, fixture in (
            (solve_transport(cornell_box(16, 16), transport_settings("draft")), None),
            (solve_transport(fixture_room(("L7",), extra=(lamp,)), transport_settings("draft")),
             "L7")):
        channel = ChannelSynthesis(solved, model)
        fixtures = FixtureSynthesis(solved, {fixture: model})
        levels = np.random.default_rng(2).integers(0, 1001, (6, 4))
        np.testing.assert_array_equal(fixtures.sensor_XYZ({fixture: levels}),
                                      channel.sensor_XYZ(levels))
        np.testing.assert_array_equal(fixtures.sensor_XYZ({fixture: levels}, direct_only=True),
                                      channel.sensor_XYZ(levels, direct_only=True))
        np.testing.assert_array_equal(fixtures.image_basis()["images"],
                                      channel.image_basis()["images"])
        np.testing.assert_array_equal(fixtures.pattern_weights({fixture: levels}),
                                      channel.pattern_weights(levels))
        # the images come from the fragments, not the basis: equal to float32 rounding and
        # the SVDs' 1e-6 truncation (both images against the 1 nm one: below 1e-6)
        images = channel.images(levels)
        np.testing.assert_allclose(fixtures.images({fixture: levels}), images,
                                   rtol=0, atol=2e-6 * np.abs(images).max())
        np.testing.assert_allclose(fixtures.image({fixture: levels[0]}), images[0],
                                   rtol=0, atol=2e-6 * np.abs(images).max())
        assert fixtures.image_basis()["ranks"] == {fixture: channel.image_basis()["ranks"]}


def test_the_image_of_a_setting_is_within_its_bound_of_the_1nm_image(model, other_model):
    """Random settings of three fixtures (two models): each pixel within the SVDs' stated
    bound (:meth:`FixtureSynthesis.image_bound`) plus float32 rounding of the 1 nm image;
    a batch of settings is each setting's image."""
    solved = solve_transport(fixture_room(("A", "B", "C")), transport_settings("draft"))
    synthesis = FixtureSynthesis(solved, {"A": model, "B": other_model, "C": model})
    fragments = synthesis.fragment_images()[0]
    assert all(e <= 1e-6 * np.linalg.norm(b[:, len(fragments.members):], 2) * 1.01
               for e, b in zip(fragments.residuals, fragments.blocks, strict=True))
    rng = np.random.default_rng(7)
    top = {f: np.asarray(m.highest_level) for f, m in synthesis.models.items()}
    rows = {f: rng.integers(0, t + 1, (5, t.size)) for f, t in top.items()}
    rows["A"][0] = 0  # one fixture dark
    images = synthesis.images(rows)
    bounds = synthesis.image_bound(rows)
    assert images.shape == (5, 24, 32, 3) and images.dtype == np.float32
    for n in range(5):
        setting = {f: r[n] for f, r in rows.items()}
        exact = synthesis.image_XYZ_exact(setting)
        scale = np.abs(exact).max()
        error = np.abs(images[n] - exact)
        assert np.all(error <= bounds[n] + 4e-7 * np.abs(exact) + 1e-7 * scale)
        assert error.max() <= 2e-6 * scale and bounds[n].max() <= 1e-4 * scale
        np.testing.assert_allclose(synthesis.image(setting), images[n], rtol=0,
                                   atol=1e-7 * scale)


def test_one_pattern_for_every_fixture_is_channel_synthesis(two, model):
    """ChannelSynthesis on a transport of fixtures gives every fixture the pattern: as a
    setting of the same levels for each."""
    channel = ChannelSynthesis(two, model)
    fixtures = FixtureSynthesis(two, {"A": model, "B": model})
    np.testing.assert_allclose(fixtures.sensor_XYZ({"A": P, "B": P}), channel.sensor_XYZ(P),
                               rtol=1e-12)
    image = channel.image(P)
    np.testing.assert_allclose(fixtures.image({"A": P, "B": P}), image,
                               atol=2e-6 * np.abs(image).max())


def test_save_and_load_keep_the_fixtures(tmp_path, two, model):
    path = tmp_path / "t.npz"
    two.save(path)
    loaded = SolvedTransport.load(path, two.key)
    assert loaded.fixtures == ("A", "B")
    assert [c.fixture for c in loaded.components] == ["A", "B"]
    setting = {"A": P, "B": Q}
    np.testing.assert_array_equal(
        FixtureSynthesis(loaded, {"A": model, "B": model}).image(setting),
        FixtureSynthesis(two, {"A": model, "B": model}).image(setting))


def test_a_file_of_the_format_before_fixtures_is_solved_again(tmp_path, two):
    import json

    path = tmp_path / "t.npz"
    two.save(path)
    with np.load(path) as data:
        arrays = dict(data)
    meta = json.loads(bytes(arrays["meta"]).decode())
    meta["format"] = 1
    for c in meta["components"]:
        del c["fixture"]
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(path, **arrays)
    with pytest.raises(RenderError, match="transport format 1, expected 2; solve it again"):
        SolvedTransport.load(path)


@pytest.mark.parametrize("models, setting, message", [
    ({"A": 0, "B": 0, "C": 0}, None, "a model for fixture 'C', which the transport does not "
                                     "have; its fixtures: A, B"),
    ({"A": 0}, None, "no channel model for fixture 'B'; give one for each of A, B"),
    ({"A": 0, "B": 0}, {"C": P}, "setting: fixture 'C' is not in the transport; its "
                                 "fixtures: A, B"),
    ({"A": 0, "B": 0}, {"A": [1001, 0, 0, 0]}, "setting: fixture 'A': pattern #0: channel "
                                               "R level 1001 is outside"),
    ({"A": 0, "B": 1}, {"B": [0, 0, 800, 0]}, "setting: fixture 'B': pattern #0: channel B "
                                              "level 800 is outside the characterised 0..700"),
    ({"A": 0, "B": 0}, {"A": [1, 2, 3]}, "setting: fixture 'A': levels of shape"),
    ({"A": 0, "B": 0}, {"A": np.zeros((2, 4)), "B": np.zeros((3, 4))},
     "setting: fixture 'A' has 2 rows of levels and another 3"),
])
def test_bad_inputs_are_one_line(two, model, other_model, models, setting, message):
    chosen = {f: (model, other_model)[i] for f, i in models.items()}
    with pytest.raises(RenderError, match=message.replace("(", r"\(").replace(")", r"\)")):
        synthesis = FixtureSynthesis(two, chosen)
        synthesis.sensor_XYZ(setting)


def test_bad_channels_of_a_net_gain(two, model):
    synthesis = FixtureSynthesis(two, {"A": model, "B": model})
    with pytest.raises(RenderError, match="fixture 'C' is not in the transport"):
        synthesis.channel_sensor_XYZ("C", 0, [1])
    with pytest.raises(RenderError, match="has no channel 'W'; its channels: R, G, B, Y"):
        synthesis.channel_sensor_XYZ("A", "W", [1])
    with pytest.raises(RenderError, match=r"channel index 4 of fixture 'A': expected 0..3"):
        synthesis.channel_sensor_XYZ("A", 4, [1])
    with pytest.raises(RenderError, match="level 1001 is outside"):
        synthesis.channel_sensor_XYZ("A", 0, [1001])


def test_a_sensors_only_transport_has_no_image(model):
    solved = solve_transport(fixture_room(("A", "B")), transport_settings("draft", image=False))
    synthesis = FixtureSynthesis(solved, {"A": model, "B": model})
    assert synthesis.sensor_XYZ({"A": P}).shape == (1, 4, 3)
    with pytest.raises(RenderError, match="solved for the sensors only"):
        synthesis.image({"A": P})


# -- the rig side -----------------------------------------------------------------------------
def test_scene_fixture_models(model):
    from rig.analysis.rendering import Channels, scene_fixture_models

    scene = fixture_room(("A", None, "B"))
    one = Channels(model, "test", False, 1.0, "test")
    other = Channels(model, "other", False, 2.0, "test")
    models = scene_fixture_models(scene, {"B": other}, one, "room.toml")
    assert list(models) == ["A", None, "B"]
    assert models["A"] is models[None] is not models["B"]
    np.testing.assert_allclose(models["B"].table, 4 * models["A"].table)
    with pytest.raises(InputError, match="room.toml: fixture 'C' is not in the scene; its "
                                         r"fixtures: A, \(no fixture\), B"):
        scene_fixture_models(scene, {"C": one}, one, "room.toml")
    with pytest.raises(InputError, match="room.toml: fixture A: no characterisation"):
        scene_fixture_models(scene, {"B": one}, None, "room.toml")
    far = replace(one, distance_m=None)
    with pytest.raises(InputError, match="luminaire 'lamp-2' has spectrum = \"channels\" and "
                                         "no scale key"):
        scene_fixture_models(scene, {"B": far}, one, "room.toml")


# -- the commands -----------------------------------------------------------------------------
@pytest.fixture()
def two_toml(tmp_path):
    """The room of :func:`fixture_room` (fixtures A and B) as a scene file, 24 x 16."""
    from .scenes import FIXTURE_ROOM_LAMPS, FIXTURES

    text = (FIXTURES / "virtual-lab-room.toml").read_text()
    text = text.replace('"../photometry/', f'"{FIXTURES.parent / "photometry"}/')
    text = text.replace('"meshes/', f'"{FIXTURES / "meshes"}/')
    text = text.replace("width = 256", "width = 24").replace("height = 192", "height = 16")
    start, end = text.index("[[luminaires]]"), text.index("[camera]")
    lamp = text[start:end]
    heads = "".join(
        lamp.replace('name = "downlight"', f'name = "lamp-{i}"')
        .replace("position = [0.3, 2.6, -0.6]", f"position = {FIXTURE_ROOM_LAMPS[i]}")
        .replace('spectrum = "channels"', f'spectrum = "channels"\nfixture = "{name}"')
        for i, name in enumerate("AB"))
    path = tmp_path / "two.toml"
    path.write_text(text[:start] + heads + text[end:])
    return path


def rig(*argv) -> int:
    from rig.cli import main

    return main([str(a) for a in argv])


def illuminance(capsys, scene, cache, *levels) -> dict:
    from .test_render_commands import CHANNELS

    assert rig("illuminance", scene, "--channels", CHANNELS, "--distance-m", 1.0, "--quality",
               "draft", "--cache", cache, "--json", *levels) == 0
    import json

    return json.loads(capsys.readouterr().out)


def test_illuminance_takes_each_fixtures_levels(two_toml, tmp_path, capsys):
    cache = tmp_path / "cache"
    both = illuminance(capsys, two_toml, cache, "--levels", "A=600,1000,300,800",
                       "--levels", "B=0,250,600,40")
    assert both["setting"] == {"A": {"R": 600, "G": 1000, "B": 300, "Y": 800},
                               "B": {"R": 0, "G": 250, "B": 600, "Y": 40}}
    assert [s["name"] for s in both["sensors"]] == ["desk", "floor-door", "wall-east",
                                                    "under-desk"]
    for s in both["sensors"]:
        assert s["illuminance_lx"] == s["Y"] > s["direct_lx"] > 0
        assert s["x"] == pytest.approx(s["X"] / (s["X"] + s["Y"] + s["Z"]))
    # A alone (B dark) plus B alone (A dark) is both, less one dark: linear in each fixture
    a = illuminance(capsys, two_toml, cache, "--levels", "A=600,1000,300,800")
    b = illuminance(capsys, two_toml, cache, "--levels", "B=0,250,600,40")
    dark = illuminance(capsys, two_toml, cache, "--pattern", "R=0")
    assert a["from_cache"] and a["setting"]["B"] == {"R": 0, "G": 0, "B": 0, "Y": 0}
    for key in ("X", "Y", "Z"):
        got = [sa[key] + sb[key] - sd[key] for sa, sb, sd in
               zip(a["sensors"], b["sensors"], dark["sensors"], strict=True)]
        assert got == pytest.approx([s[key] for s in both["sensors"]], rel=1e-9)
    # --pattern alone is every fixture at the pattern; beside --levels, the others' levels
    pattern = illuminance(capsys, two_toml, cache, "--pattern", "R=600,G=1000,B=300,Y=800")
    same = illuminance(capsys, two_toml, cache, "--levels", "A=600,1000,300,800",
                       "--pattern", "R=600,G=1000,B=300,Y=800")
    assert "setting" not in pattern and same["setting"]["B"] == same["setting"]["A"]
    assert [s["Y"] for s in same["sensors"]] == pytest.approx(
        [s["Y"] for s in pattern["sensors"]], rel=1e-9)


@pytest.mark.parametrize("levels, message", [
    ("C=1,2,3,4", "--levels 'C=1,2,3,4': fixture 'C' is not in {scene}; its fixtures: A, B"),
    ("A=1,2,3", "--levels 'A=1,2,3': expected 4 whole levels for fixture 'A', in its "
                "channels' order R, G, B, Y"),
    ("A", "--levels 'A': expected FIXTURE=L,L,.. such as L3=100,200,300,400"),
    ("A=1,2,3,1001", "--levels 'A=1,2,3,1001': pattern #0: channel Y level 1001 is outside"),
])
def test_bad_levels_are_one_line_and_exit_2(two_toml, tmp_path, capsys, levels, message):
    from .test_render_commands import CHANNELS

    assert rig("illuminance", two_toml, "--channels", CHANNELS, "--distance-m", 1.0,
               "--quality", "draft", "--no-cache", "--levels", levels) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"rig illuminance: error: {message.format(scene=two_toml)}")
    assert "\n" not in err


def test_render_takes_each_fixtures_levels(two_toml, tmp_path, capsys):
    from PIL import Image

    from .test_render_commands import CHANNELS

    png = tmp_path / "two.png"
    assert rig("render", two_toml, "--channels", CHANNELS, "--distance-m", 1.0, "--quality",
               "draft", "--no-cache", "--levels", "B=0,250,600,40", "--out", png) == 0
    text = Image.open(png).text
    assert text["setting"] == "A R=0,G=0,B=0,Y=0; B R=0,G=250,B=600,Y=40"
    assert "fixtures A R=0,G=0,B=0,Y=0; B R=0,G=250,B=600,Y=40" in capsys.readouterr().err


def test_the_benchmarks_room_has_sixteen_fixtures_on_the_ceiling():
    from rig.bench.fixtures import grid_scene

    fixtures, shared, one = (grid_scene(case) for case in ("fixtures", "shared", "one"))
    assert fixtures.fixtures() == tuple(f"L{i}" for i in range(1, 17))
    assert shared.fixtures() == (None,) and one.fixtures() == (None,)
    assert len(components_of(fixtures)) == 16 and len(components_of(shared)) == 1
    positions = np.array([lum.position for lum in fixtures.luminaires])
    assert np.unique(positions[:, [0, 2]], axis=0).shape == (16, 2)
    assert np.all(np.abs(positions[:, 0]) < 2) and np.all(np.abs(positions[:, 2]) < 2.5)
    np.testing.assert_array_equal(positions, [lum.position for lum in shared.luminaires])
    assert {lum.distribution.key() for lum in fixtures.luminaires} == \
        {one.luminaires[0].distribution.key()}
