"""Rigs of several luminaires and heads: the TOML read, and every bad input in one line."""

import pytest

from rig.config.campaigns import campaign_from_toml, check_campaign_rig
from rig.config.rigs import load_rig, rig_from_toml
from rig.errors import InputError

RIG = """
name = "two-buses"
[[buses]]
name = "A"
driver = "modbus-rtu"
port = "/dev/ttyUSB0"
baudrate = 9600
[[luminaires]]
name = "L1"
watts = { R = 9, G = 9, B = 8, Y = 10 }
[luminaires.dimmer]
bus = "A"
device_id = 1
[[luminaires]]
name = "L2"
channels = ["W"]
watts = { W = 20 }
power_curve = { level = [0, 500, 1000], fraction = [0.05, 0.42, 1.0] }
[luminaires.dimmer]
bus = "A"
device_id = 1
registers = { W = 4 }
[[luminaires]]
name = "L3"
[luminaires.dimmer]
driver = "modbus-tcp"
port = "192.168.0.21:502"
device_id = 7
[meter]
driver = "cl200a"
port = "/dev/ttyUSB1"
[[meter.heads]]
head = 0
name = "desk-1"
[[meter.heads]]
head = 29
name = "window"
sensor = "desk-window"
"""


def load(tmp_path, text):
    path = tmp_path / "rig.toml"
    path.write_text(text)
    return load_rig(path)


def test_luminaires_buses_heads_and_power_are_read(tmp_path):
    rig = load(tmp_path, RIG)
    assert rig.many and not rig.single and rig.luminaire_names() == ("L1", "L2", "L3")
    l1, l2, l3 = rig.luminaires
    # L1 and L2 share one link (bus A: one port, one client); L3 has its own
    assert l1.dimmer.link_key() == l2.dimmer.link_key() != l3.dimmer.link_key()
    assert (l2.dimmer.baudrate, l2.dimmer.device_id, l2.dimmer.register_addresses()) == \
        (9600, 1, (4,))
    assert l1.dimmer.register_addresses() == (0, 1, 2, 3)
    assert l1.power_w((1000, 0, 500, 0)) == pytest.approx(9 + 4)
    # the curve is joined linearly: at 250, halfway between 0.05 and 0.42
    assert l2.power_w((250,)) == pytest.approx(20 * (0.05 + 0.42) / 2)
    assert [(h.head, h.name, h.sensor) for _, h in rig.heads()] == \
        [(0, "desk-1", "desk-1"), (29, "window", "desk-window")]
    with pytest.raises(InputError, match="this rig has 3 luminaires"):
        rig.dimmer  # noqa: B018 - the one-luminaire accessor refuses


def test_the_one_luminaire_form_is_one_luminaire_and_one_head():
    rig = load_rig("virtual")
    assert not rig.many and rig.luminaire_names() == ("luminaire",)
    assert rig.dimmer is rig.luminaires[0].dimmer
    assert [(h.head, h.name) for _, h in rig.heads()] == [(0, "")]


@pytest.mark.parametrize("edit, message", [
    (('registers = { W = 4 }', 'registers = { W = 2 }'),
     r"L2 W is on unit id 1 register 2 of port '/dev/ttyUSB0', as L1 B is; each channel needs "
     r"its own unit id and register"),
    (("head = 29", "head = 30"), r"key 'meter.heads\[1\].head': 30 is not allowed; expected an "
     r"integer 0..29"),
    (("fraction = [0.05, 0.42, 1.0]", "fraction = [0.05, 0.6, 0.5]"),
     r"key 'luminaires\[1\].power_curve.fraction'.* is not monotone: it falls from 0.6 at "
     r"level 500 to 0.5 at level 1000"),
    (('bus = "A"\ndevice_id = 1\nregisters', 'bus = "B"\ndevice_id = 1\nregisters'),
     r"key 'luminaires\[1\].dimmer.bus': 'B' is not a bus of this rig; its \[\[buses\]\]: A"),
    (('name = "L3"', 'name = "L1"'), r"'L1' names a second luminaire \(luminaires\[0\]\)"),
    (('name = "window"', 'name = "desk-1"'), r"head name 'desk-1' is used twice"),
    (("watts = { W = 20 }", "watts = { R = 20 }"), r"unknown key 'luminaires\[1\].watts.R'; "
     r"allowed keys in \[luminaires\[1\].watts\]: W"),
    (('channels = ["W"]', 'channels = ["W", "W"]'), r"key 'luminaires\[1\].channels'.*distinct"),
    (('device_id = 7', 'device_id = 248'), r"luminaires\[2\].dimmer.device_id': 248 is not "
     r"allowed; expected an integer 1..247"),
])
def test_bad_rigs_are_refused_in_one_line(tmp_path, edit, message):
    old, new = edit
    assert old in RIG
    with pytest.raises(InputError, match=message) as error:
        load(tmp_path, RIG.replace(old, new, 1))
    assert "\n" not in str(error.value)


def test_a_port_shared_without_a_bus_must_agree(tmp_path):
    text = RIG.replace('device_id = 7', 'device_id = 7\nretries = 2').replace(
        'port = "192.168.0.21:502"', 'port = "192.168.0.21:502"')
    text += """
[[luminaires]]
name = "L4"
[luminaires.dimmer]
driver = "modbus-tcp"
port = "192.168.0.21:502"
device_id = 8
"""
    with pytest.raises(InputError, match=r"luminaires\[3\].dimmer'.*retries differ"):
        load(tmp_path, text)


GAINS = """
name = "gains"
instruments = ["meter"]
settle_s = 0.1
[patterns.gains]
levels = [500, 1000]
"""


def test_a_gains_plan_lights_each_channel_alone(tmp_path):
    rig = load(tmp_path, RIG)
    campaign = check_campaign_rig(campaign_from_toml(GAINS, "gains.toml"), rig)
    steps = list(campaign.plan())
    assert campaign.step_count() == len(steps) == 1 + (4 + 1 + 4) * 2
    assert steps[0].kind == "dark" and all(v == 0 for _, levels in steps[0].setting
                                           for v in levels)
    lit = [[(n, i) for n, levels in s.setting for i, v in enumerate(levels) if v]
           for s in steps[1:]]
    assert all(len(x) == 1 for x in lit)
    assert lit[8:10] == [[("L2", 0)], [("L2", 0)]]  # the white channel, at 500 then 1000
    assert steps[9].setting[1] == ("L2", (500,)) and steps[9].levels == (0, 0, 0, 0)


def test_a_grid_is_shown_by_the_listed_luminaires_the_others_held(tmp_path):
    rig = load(tmp_path, RIG)
    text = """
name = "grid"
instruments = ["meter"]
settle_s = 0
luminaires = ["L1", "L3"]
others_level = 0
[patterns.grid]
levels = [0, 1000]
"""
    steps = list(check_campaign_rig(campaign_from_toml(text, "grid.toml"), rig).plan())
    assert len(steps) == 16
    assert steps[5].setting == (("L1", steps[5].levels), ("L2", (0,)), ("L3", steps[5].levels))
    bad = text.replace('["L1", "L3"]', '["L1", "L2"]')
    with pytest.raises(InputError, match=r"cannot be shown by L2 \(W\)"):
        check_campaign_rig(campaign_from_toml(bad, "grid.toml"), rig)
    unknown = text.replace('["L1", "L3"]', '["L1", "L9"]')
    with pytest.raises(InputError, match=r"'luminaires': L9 not in the rig \(its luminaires: "
                                         r"L1, L2, L3\)"):
        check_campaign_rig(campaign_from_toml(unknown, "grid.toml"), rig)


def test_a_characterisation_on_many_luminaires_measures_each_alone(tmp_path):
    rig = load(tmp_path, RIG.replace('channels = ["W"]', 'channels = ["R", "G"]').replace(
        "watts = { W = 20 }", "").replace('registers = { W = 4 }', 'registers = { R = 4, G = 5 }'))
    text = """
name = "char"
instruments = ["meter"]
settle_s = 0
[patterns.single_channel]
channels = ["R", "G", "B", "Y"]
levels = [1000]
dark = true
"""
    steps = list(check_campaign_rig(campaign_from_toml(text, "c.toml"), rig).plan())
    assert len(steps) == 1 + 4 + 2 + 4
    assert steps[5].setting == (("L1", (0, 0, 0, 0)), ("L2", (1000, 0)), ("L3", (0, 0, 0, 0)))


def test_keys_for_several_luminaires_are_refused_on_one():
    rig = load_rig("virtual")
    with pytest.raises(InputError, match="key 'luminaires': rig .* has one luminaire"):
        check_campaign_rig(campaign_from_toml(GAINS.replace(
            "[patterns.gains]", 'luminaires = ["L1"]\n[patterns.gains]'), "g.toml"), rig)
    with pytest.raises(InputError, match="'patterns.gains': rig .* has one luminaire"):
        check_campaign_rig(campaign_from_toml(GAINS, "g.toml"), rig)


def test_the_rig_text_kept_in_a_run_reads_back_the_same(tmp_path):
    rig = load(tmp_path, RIG)
    again = rig_from_toml(rig.toml_text, "run 1 rig")
    assert again.luminaires == rig.luminaires and again.meters == rig.meters
