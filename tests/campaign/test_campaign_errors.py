"""Malformed campaigns: every error names the file, the dotted key and what is allowed."""

from pathlib import Path

import pytest

from rig.config.campaigns import check_campaign_rig, load_campaign
from rig.config.rigs import rig_from_toml
from rig.errors import InputError

GOOD = """\
name = "grid"
instruments = ["meter"]
settle_s = 0.5
order = "random"
seed = 3
reference = [500, 500, 500, 500]
reference_every = 10
on_device_error = "retry"
retries = 2

[patterns.grid]
levels = { start = 100, stop = 1000, step = 100 }
B = 0
"""


def load(tmp_path: Path, text: str):
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return path, load_campaign(path)


def test_the_good_campaign_loads(tmp_path):
    _, c = load(tmp_path, GOOD)
    assert c.patterns.channel_levels[2] == (0,)
    assert c.step_count() == 1000 + 101 and c.after_retries == "stop"
    assert c.toml_text == GOOD


@pytest.mark.parametrize(
    ("old", "new", "names"),
    [
        ('order = "random"', 'order = "snake"',
         ["'order'", "'as-listed', 'serpentine', 'random'"]),
        ("settle_s = 0.5", "setle_s = 0.5", ["'setle_s'", "allowed keys at the top level",
                                              "settle_s"]),
        ("settle_s = 0.5", "settle_s = -1", ["'settle_s'", ">= 0"]),
        ("settle_s = 0.5", "settle_s = 0.5\nspectrometer_distance_m = 5",
         ["'spectrometer_distance_m'", "only allowed with 'spectrometer' in instruments"]),
        ('instruments = ["meter"]', 'instruments = ["meter", "spectrometer"]\n'
         "spectrometer_distance_m = nan", ["'spectrometer_distance_m'", "a number > 0 (m)"]),
        ("settle_s = 0.5", "settle_s = '0.5'", ["'settle_s'", "a number >= 0 and <= 604800 (s)"]),
        ("settle_s = 0.5\n", "", ["missing key 'settle_s'", "a number >= 0"]),
        ('["meter"]', '["meter", "spectro"]', ["'instruments'", "'meter', 'spectrometer'"]),
        ('["meter"]', "[]", ["'instruments'", "non-empty list"]),
        ("levels = {", "levles = {", ["'patterns.grid.levles'", "levels, R, G, B, Y"]),
        ("B = 0", "B = 1001", ["'patterns.grid.B'", "0..1000"]),
        ("B = 0", "B = [100, 100]", ["'patterns.grid.B'", "repeats a level"]),
        ("step = 100", "step = 200", ["'patterns.grid.levels.stop'", "start + k * step"]),
        ("step = 100", "stride = 100", ["'patterns.grid.levels.stride'", "start, stop, step"]),
        ("seed = 3\n", "", ["missing key 'seed'", "order = 'random'"]),
        ('order = "random"', 'order = "as-listed"', ["'seed'", "only allowed with order"]),
        ("reference = [500, 500, 500, 500]", "reference = [500, 500, 500]",
         ["'reference'", "[R, G, B, Y]", "0..1000"]),
        ("reference = [500, 500, 500, 500]\n", "", ["'reference_every'", "only allowed with"]),
        ("retries = 2", "retries = 0", ["'retries'", "integer 1..100"]),
        ('"retry"', '"ignore"', ["'on_device_error'", "'retry', 'skip', 'stop'"]),
        ("retries = 2", "retries = 2\nafter_retries = 'pause'", ["'after_retries'",
                                                                 "'skip', 'stop'"]),
        ("[patterns.grid]", "[patterns.grids]", ["'patterns.grids'", "grid, list, single_channel"]),
        ("[patterns.grid]", "[patterns.grid]\n[patterns.list]\n",
         ["'patterns'", "exactly one of"]),
        ("settle_s = 0.5", "settle_s = 0.5\nmax_level = true", ["'max_level'", "integer 1..65535"]),
        ("settle_s = 0.5", "settle_s = 0.5\nwarmup_s = 60", ["missing key 'warmup_levels'",
                                                             "warmup_s > 0"]),
        ("name = ", "name = [", ["not valid TOML"]),
    ],
)
def test_a_mistake_names_file_key_and_what_is_allowed(tmp_path, old, new, names):
    assert old in GOOD
    with pytest.raises(InputError) as caught:
        load(tmp_path, GOOD.replace(old, new, 1))
    message = str(caught.value)
    assert message.startswith(str(tmp_path / "campaign.toml"))
    for name in names:
        assert name in message


@pytest.mark.parametrize(
    ("patterns", "names"),
    [
        ("[patterns]\nlist = [[1, 2, 3, 4], [1, 2, 3]]", ["'patterns.list[1]'", "[R, G, B, Y]"]),
        ("[patterns]\nlist = []", ["'patterns.list'", "non-empty list"]),
        ("[patterns.single_channel]\nlevels = [0, 1]", ["'patterns.single_channel.levels'",
                                                        "1..1000", "dark = true"]),
        ("[patterns.single_channel]\nlevels = [1, 1001]", ["'patterns.single_channel.levels'",
                                                           "1..1000"]),
        ("[patterns.single_channel]\nlevels = 5\nchannels = ['R', 'W']",
         ["'patterns.single_channel.channels'", "'R', 'G', 'B', 'Y'"]),
        ("[patterns.single_channel]\nlevels = 5\ndark = 1",
         ["'patterns.single_channel.dark'", "true or false"]),
        ("[patterns.grid]\nR = 5", ["'patterns.grid.G'", "patterns.grid.levels"]),
    ],
)
def test_pattern_mistakes(tmp_path, patterns, names):
    text = 'name = "p"\ninstruments = ["meter"]\nsettle_s = 1\n' + patterns + "\n"
    with pytest.raises(InputError) as caught:
        load(tmp_path, text)
    for name in names:
        assert name in str(caught.value)


def test_serpentine_needs_a_grid(tmp_path):
    text = ('name = "p"\ninstruments = ["meter"]\nsettle_s = 1\norder = "serpentine"\n'
            "[patterns]\nlist = [[1, 2, 3, 4]]\n")
    with pytest.raises(InputError, match="'order'.*allowed values: 'as-listed', 'random'"):
        load(tmp_path, text)


def test_a_rig_without_the_instrument_or_on_another_scale_is_refused(tmp_path):
    _, c = load(tmp_path, GOOD)
    rig = rig_from_toml('name = "r"\n[dimmer]\ndriver = "modbus-rtu"\nport = "/dev/ttyS0"\n'
                        "device_id = 1\nmax_level = 255\n", "r.toml")
    with pytest.raises(InputError, match="meter not configured in rig r.toml"):
        check_campaign_rig(c, rig)
    rig = rig_from_toml(rig.toml_text + '[meter]\ndriver = "cl200a"\nport = "/dev/ttyS1"\n',
                        "r.toml")
    with pytest.raises(InputError, match="'max_level': 1000, but the dimmer of rig r.toml"):
        check_campaign_rig(c, rig)
