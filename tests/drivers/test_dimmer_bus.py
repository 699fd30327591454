"""Several dimmers on one Modbus line: one ModbusLink (one pymodbus client, one lock) per
port, each dimmer its own unit id, register map and channel count; the emulator serves
them all on one RTU pty or one loopback TCP server (docs/drivers.md, "Shared links")."""

from __future__ import annotations

import threading
from dataclasses import replace

import pytest
from pymodbus.constants import DeviceInformation

from drivers.cassette import load_cassette
from drivers.dimmer import DEFAULT_MAP, Dimmer, ModbusLink, RegisterMap, register_runs
from drivers.dimmer_emulator import IDENTITY, DimmerEmulator, DimmerUnit, identity_of
from drivers.errors import ConfigError, ConnectionLost, DeviceTimeout, DimmerError
from tests.drivers.modbus_frames import read_holding, rtu, write_multiple

TIMEOUT_S = 0.3
WHITE = RegisterMap(channels=(0,))
"""A one-channel (white) dimmer: its level in register 0."""
SPLIT = RegisterMap(channels=(10, 11, 20, 21), fade_ms=30, pwm_cycle=31)
"""Four channels in two runs of contiguous registers: 10-11 and 20-21."""


def three_units(seen: dict[int, list]) -> DimmerEmulator:
    """Units 1 (RGBY, the default map), 2 (white, max 255) and 3 (RGBY on 10, 11, 20, 21)."""
    return DimmerEmulator.bus({
        1: DimmerUnit(seen.setdefault(1, []).append),
        2: DimmerUnit(seen.setdefault(2, []).append, WHITE, max_level=255),
        3: DimmerUnit(seen.setdefault(3, []).append, SPLIT)})


def serve(emulator: DimmerEmulator, mode: str, **link_options) -> ModbusLink:
    if mode == "tcp":
        return ModbusLink(tcp=emulator.serve_tcp(), timeout_s=TIMEOUT_S, **link_options)
    return ModbusLink(emulator.serve_rtu(), timeout_s=TIMEOUT_S, **link_options)


def on(link: ModbusLink) -> tuple[Dimmer, Dimmer, Dimmer]:
    return (Dimmer(link=link, device_id=1),
            Dimmer(link=link, device_id=2, register_map=WHITE, max_level=255),
            Dimmer(link=link, device_id=3, register_map=SPLIT))


@pytest.mark.timeout(20)
@pytest.mark.parametrize("mode", ["rtu", "tcp"])
def test_three_dimmers_on_one_link_each_set_and_read_back(mode):
    seen: dict[int, list] = {}
    emulator = three_units(seen)
    with emulator:
        link = serve(emulator, mode)
        d1, d2, d3 = on(link)
        assert d1._client is d2._client is d3._client is link.client  # one client
        assert d1.set_levels(1, 2, 3, 4) == (1, 2, 3, 4)
        assert d2.set_levels(200) == (200,)
        assert d3.set_levels(5, 6, 7, 8) == (5, 6, 7, 8)
        assert (d1.get_levels(), d2.get_levels(), d3.get_levels()) == (
            (1, 2, 3, 4), (200,), (5, 6, 7, 8))
        for dimmer in (d1, d2, d3):
            dimmer.close()
        assert link.closed and not link.client.connected  # the last one closed it
    assert {unit: emulator.unit_levels(unit) for unit in (1, 2, 3)} == {
        1: (1, 2, 3, 4), 2: (200,), 3: (5, 6, 7, 8)}
    # non-contiguous registers: one write per run, so the dimmer hears two changes
    assert seen == {1: [(1, 2, 3, 4)], 2: [(200,)], 3: [(5, 6, 0, 0), (5, 6, 7, 8)]}
    assert emulator.units[1].requests == ["identify", "write", "read", "read"]
    assert emulator.units[3].requests == ["identify", "write", "write", "read", "read",
                                          "read", "read"]
    assert (d1.channels, d2.channels, d3.channels) == (("R", "G", "B", "Y"), ("W",),
                                                       ("R", "G", "B", "Y"))


@pytest.mark.timeout(20)
@pytest.mark.parametrize("mode", ["rtu", "tcp"])
def test_each_unit_identifies_itself(mode):
    emulator = three_units({})
    with emulator, serve(emulator, mode) as link:
        d1, d2, d3 = on(link)
        assert d1.identity == d3.identity == IDENTITY
        assert d2.identity == identity_of(WHITE) and "1-channel" in d2.identity
        assert "EMULATED" in d2.name and "(id 2)" in d2.name
        for unit in (1, 2, 3):
            answer = link.exchange("test", lambda client, unit=unit: (
                client.read_device_information(read_code=DeviceInformation.REGULAR,
                                               device_id=unit)))
            assert answer.information[6] == b"unit %d" % unit
        assert link.exchange("test", lambda client: client.read_device_information(
            read_code=DeviceInformation.BASIC, device_id=2)).information[1] == \
            b"W-1x255-EMU"


@pytest.mark.timeout(20)
def test_the_frames_on_the_bus_are_addressed_and_split_by_run(tmp_path):
    # recorded through record://, so every byte the link wrote is in the cassette;
    # the expected frames are built from the Modbus specification (modbus_frames.py)
    emulator = three_units({})
    cassette = tmp_path / "bus.jsonl"
    with emulator:
        port = emulator.serve_rtu()
        with ModbusLink(f"record://{port}?cassette={cassette}", timeout_s=TIMEOUT_S) as link:
            _, d2, d3 = on(link)
            d2.set_levels(17)
            d3.set_levels(5, 6, 7, 8)
    written = [event.data for event in load_cassette(cassette).events
               if event.direction == "write"][3:]  # after the three identify requests
    assert written == [
        rtu(2, write_multiple(0, [17])), rtu(2, read_holding(0, 1)),
        rtu(3, write_multiple(10, [5, 6])), rtu(3, write_multiple(20, [7, 8])),
        rtu(3, read_holding(10, 2)), rtu(3, read_holding(20, 2))]
    header_device = load_cassette(cassette).header["device"]
    assert "unit 2: " in header_device and "unit 3: " in header_device


@pytest.mark.timeout(30)
@pytest.mark.parametrize("mode", ["rtu", "tcp"])
def test_threads_on_two_dimmers_of_one_link_never_interleave(mode):
    emulator = three_units({})
    failures: list[BaseException] = []
    rounds = 12
    with emulator, serve(emulator, mode) as link:
        d1, _, d3 = on(link)

        def hammer(dimmer: Dimmer, levels_of) -> None:
            try:
                for k in range(rounds):
                    assert dimmer.set_levels(*levels_of(k)) == levels_of(k)
            except BaseException as error:  # noqa: BLE001 - reported by the main thread
                failures.append(error)

        threads = [threading.Thread(target=hammer, args=(d1, lambda k: (k, k + 1, k + 2, 9))),
                   threading.Thread(target=hammer, args=(d3, lambda k: (k, 2 * k, 3 * k, 4)))]
        start = len(emulator.traffic)
        for thread in threads:
            thread.start()
        for thread in threads:
            thread.join()
    assert failures == []
    assert emulator.unit_levels(1) == (rounds - 1, rounds, rounds + 1, 9)
    assert emulator.unit_levels(3) == (rounds - 1, 2 * (rounds - 1), 3 * (rounds - 1), 4)
    traffic = emulator.traffic[start:]
    # one exchange at a time: each request answered, for its own unit, before the next
    exchanges = []
    for request, reply in zip(traffic[::2], traffic[1::2], strict=True):
        assert request[0] == "request" and reply[0] == "reply" and request[1:] == reply[1:]
        exchanges.append(request[1:])
    # and each set_levels one step: its writes and read-back with no other unit between
    steps = {1: [(1, "write"), (1, "read")],
             3: [(3, "write"), (3, "write"), (3, "read"), (3, "read")]}
    at = 0
    while at < len(exchanges):
        step = steps[exchanges[at][0]]
        assert exchanges[at: at + len(step)] == step, exchanges[at: at + len(step)]
        at += len(step)
    assert len(exchanges) == rounds * (2 + 4)


def test_two_dimmers_on_one_unit_need_different_registers():
    emulator = DimmerEmulator(register_map=RegisterMap(channels=tuple(range(8)), fade_ms=40,
                                                       pwm_cycle=41))
    with emulator, serve(emulator, "tcp") as link:
        left = Dimmer(link=link, register_map=RegisterMap(channels=(0, 1, 2, 3), fade_ms=40,
                                                          pwm_cycle=41))
        right = Dimmer(link=link, register_map=RegisterMap(channels=(4, 5, 6, 7),
                                                           fade_ms=40, pwm_cycle=41))
        assert left.set_levels(1, 2, 3, 4) == (1, 2, 3, 4)
        assert right.set_levels(5, 6, 7, 8) == (5, 6, 7, 8)
        assert emulator.levels == (1, 2, 3, 4, 5, 6, 7, 8)
        with pytest.raises(ConfigError, match="unit 1 register 3 is already a channel"):
            Dimmer(link=link, register_map=RegisterMap(channels=(3,), fade_ms=40,
                                                       pwm_cycle=41))


def test_a_one_channel_dimmer_takes_one_level():
    emulator = DimmerEmulator(register_map=WHITE, max_level=500)
    with emulator, Dimmer(tcp=emulator.serve_tcp(), timeout_s=TIMEOUT_S, register_map=WHITE,
                          max_level=500) as dimmer:
        assert dimmer.identity == identity_of(WHITE)
        assert dimmer.set_levels(500) == (500,) and emulator.levels == (500,)
        with pytest.raises(ConfigError, match=r"levels: give 1 \(W\), got 4"):
            dimmer.set_levels(1, 2, 3, 4)
        with pytest.raises(ConfigError, match=r"level W=501: allowed whole numbers 0..500"):
            dimmer.set_levels(501)
        assert dimmer.above_max_level((501,)) == {"W": 501}


@pytest.mark.timeout(10)
def test_a_closed_link_refuses_requests_and_reopens_for_a_new_dimmer():
    emulator = three_units({})
    with emulator:
        link = serve(emulator, "rtu")
        d1 = Dimmer(link=link, device_id=1)
        link.close()
        with pytest.raises(ConnectionLost, match="is closed"):
            d1.get_levels()
        d1.close()
        d2 = Dimmer(link=link, device_id=2, register_map=WHITE, max_level=255)
        assert not link.closed and d2.set_levels(3) == (3,)
        d2.close()
        assert link.closed


@pytest.mark.timeout(10)
@pytest.mark.parametrize("mode,error,match", [
    ("rtu", DeviceTimeout, "read levels"), ("tcp", DimmerError, "exception 11")])
def test_a_unit_nobody_serves(mode, error, match):
    # RTU: no device answers id 9; TCP: the gateway answers exception 11 (target absent)
    emulator = three_units({})
    with emulator, serve(emulator, mode, retries=0) as link:
        dimmer = Dimmer(link=link, device_id=9, identity="absent dimmer")
        assert dimmer.identity == "absent dimmer"  # function 43 unanswered
        with pytest.raises(error, match=match):
            dimmer.get_levels()


def test_link_settings_belong_to_the_link():
    with pytest.raises(ConfigError, match="exactly one"):
        ModbusLink()
    with pytest.raises(ConfigError, match="parity='X'"):
        ModbusLink("/dev/null", parity="X")
    emulator = DimmerEmulator()
    with emulator, serve(emulator, "tcp") as link:
        with pytest.raises(ConfigError, match="baudrate, timeout_s|timeout_s, baudrate"):
            Dimmer(link=link, baudrate=9600, timeout_s=1.0)
        with pytest.raises(ConfigError, match="exactly one"):
            Dimmer("/dev/null", link=link)


def test_a_map_derived_from_the_default_takes_the_names_of_its_channel_count():
    # dataclasses.replace keeps the fields given: the names follow the channels
    assert replace(DEFAULT_MAP, channels=(7,)).channel_names == ("W",)
    assert RegisterMap(channels=(0, 1), names=("warm", "cold")).channel_names == (
        "warm", "cold")
    with pytest.raises(ConfigError, match="one distinct name per channel"):
        RegisterMap(channels=(0, 1), names=("W",))


def test_register_runs_split_at_gaps_and_at_123_registers():
    assert register_runs((3, 2, 1, 0)) == ((0, (3, 2, 1, 0)),)
    assert register_runs((0, 2)) == ((0, (0,)), (2, (1,)))
    runs = register_runs(tuple(range(130)))
    assert [(first, len(indices)) for first, indices in runs] == [(0, 123), (123, 7)]
