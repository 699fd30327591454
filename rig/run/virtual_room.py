"""The virtual lab for a rig of several luminaires and meter heads: a simulated room.

Each rig luminaire is its own simulated luminaire: the lab's type (``[luminaire]`` of the
virtual lab's TOML) with its own binning, lumen depreciation and heat sink drawn from
``luminaire.spread`` and the lab's seed (:func:`sim.instruments.luminaire.vary_luminaire`),
its own levels (its dimmer's registers on its bus) and its own junction temperatures.
Each meter head stands at a sensor of the rig's room (the rig's ``scene``) and reads every
luminaire through the room's transport, solved once for all of them (one component per
fixture), and through the meter's own mismatched filters, plus its noise. The
spectroradiometer sits on the axis of each luminaire at the lab's ``instruments.distance_m``,
as on a bench where every luminaire is characterised alone: it reads the sum of the lit
luminaires' on-axis spectra.

Everything it makes is SIMULATED, as the one-luminaire lab's is; its noise, virtual time
and resumes follow :mod:`rig.run.virtual_lab`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from drivers.cl200a_emulator import CL200AEmulator
from drivers.dimmer import RegisterMap
from drivers.dimmer_emulator import DimmerEmulator, DimmerUnit
from rig.config.rigs import RigConfig
from rig.config.virtual_lab import VirtualLabConfig
from rig.errors import InputError
from rig.run.lights import link_port_key, meter_port_key
from rig.run.virtual_lab import INSTRUMENT_CODES, VirtualLab
from sim.instruments.channels import CHANNELS
from sim.instruments.luminaire import vary_luminaire
from sim.instruments.meter_model import round_significant

log = logging.getLogger(__name__)
ROOM_QUALITY = "normal"
"""The transport quality of the room the heads read through (sensors only)."""


@dataclass(frozen=True)
class Room:
    """The rig's room for the virtual lab: its solved transport and where each head is."""

    scene_name: str
    transport: object
    """A :class:`sim.render.solved.SolvedTransport` (sensors only)."""
    sensor_of_head: dict[str, int]
    """Head name -> the transport's sensor index."""


def solve_room(rig: RigConfig) -> Room:
    """The rig's room solved for the virtual lab (sensors only, :data:`ROOM_QUALITY`); each
    run solves it anew (a few seconds for the built-in office)."""
    from rig.config.rig_scene import check_rig_scene, scene_path
    from rig.config.scenes import load_scene
    from sim.render import solve_transport, transport_settings

    path = scene_path(rig)
    scene = load_scene(path)
    check_rig_scene(rig, scene, str(path))
    solved = solve_transport(scene, transport_settings(ROOM_QUALITY, image=False))
    index = {s.name: i for i, s in enumerate(scene.sensors)}
    return Room(scene.name, solved, {h.name: index[h.sensor] for _, h in rig.heads()})


class VirtualRoomLab(VirtualLab):
    """The virtual lab of a rig of several luminaires: start with :meth:`start`; its ports
    replace the rig's ``virtual`` ones (keys of :mod:`rig.run.lights`)."""

    def __init__(self, config: VirtualLabConfig, rig: RigConfig, room: Room,
                 faults: dict[str, str] | None = None) -> None:
        super().__init__(config, rig, faults)
        odd = [f"{lum.name} ({', '.join(c for c in lum.channels if c not in CHANNELS)})"
               for lum in rig.luminaires if any(c not in CHANNELS for c in lum.channels)]
        if odd:
            raise InputError(f"{rig.source}: the virtual lab models R, G, B, Y channels only; "
                             f"{', '.join(odd)} cannot be simulated")
        self.room = room
        self.physics = {lum.name: vary_luminaire(config.luminaire, config.spread,
                                                 np.random.default_rng([config.seed, 1000 + k]))
                        for k, lum in enumerate(rig.luminaires)}
        self.lit = {lum.name: np.zeros(4, np.int64) for lum in rig.luminaires}
        self._observer = config.meter.observer()
        self._heads_cache: tuple | None = None
        if config.distance_m is None:
            raise InputError(f"{config.source}: no instruments.distance_m: the lab's luminaires "
                             "cannot be placed in a room without it")

    # --- the physics ------------------------------------------------------------------
    def _on_unit_levels(self, lum_name: str, levels) -> None:
        channels = self.rig.luminaire(lum_name).channels
        full = np.zeros(4, np.int64)
        for channel, level in zip(channels, levels, strict=True):
            full[CHANNELS.index(channel)] = level
        self.lit[lum_name] = full

    def luminaire_spectrum(self, name: str) -> np.ndarray:
        """(W,) spectral irradiance luminaire ``name`` gives on its axis at the lab's
        distance now, W/(m^2 nm)."""
        return self.physics[name].spectra(self.lit[name][np.newaxis], self.time_on_s())[0]

    def true_spectrum(self) -> np.ndarray:
        return sum(self.luminaire_spectrum(name) for name in self.physics)

    def heads_XYZ(self) -> np.ndarray:
        """(S, 3) filtered XYZ (lx) at every sensor of the room, noise-free: each luminaire's
        spectral intensity ``E d^2`` through the room's transport and the meter's filters.
        Kept while the levels and the virtual time stay (a trigger asks once per head)."""
        key = (tuple(int(v) for levels in self.lit.values() for v in levels), self.time_on_s())
        if self._heads_cache is None or self._heads_cache[0] != key:
            self._heads_cache = (key, self._heads_XYZ())
        return self._heads_cache[1]

    def _heads_XYZ(self) -> np.ndarray:
        from sim.photometry import axis_irradiance_to_intensity

        solved = self.room.transport
        d = self.config.distance_m
        intensity = {name: axis_irradiance_to_intensity(self.luminaire_spectrum(name), d)
                     for name in self.physics}
        spectra = [intensity[c.fixture] if isinstance(c.spectrum, str) else c.spectrum
                   for c in solved.components]
        return solved.sensor_XYZ(spectra, observer=self._observer)

    def head_xyz(self, meter_name: str):
        """The meter's callable for its heads: head number -> displayed XYZ (lx)."""
        heads = {h.head: h.name for m, h in self.rig.heads() if m.name == meter_name}
        rig_meter = next(m for m in self.rig.meters if m.name == meter_name)
        order = [h.name for h in rig_meter.heads]

        def xyz(head: int) -> tuple[float, float, float]:
            name = heads[head]
            filtered = self.heads_XYZ()[self.room.sensor_of_head[name]]
            rng = self._head_rng(order.index(name))
            XYZ = self.config.meter.add_noise(filtered, rng)[0]
            return tuple(float(v) for v in round_significant(XYZ, self.config.meter.digits))

        return xyz

    def _head_rng(self, head_index: int) -> np.random.Generator:
        index, repeat = self._step if self._step is not None else (-1, next(self._unplanned))
        return np.random.default_rng([self.config.seed, index + 1, repeat,
                                      INSTRUMENT_CODES["meter"], head_index])

    # --- serving ----------------------------------------------------------------------
    def _unit(self, luminaires) -> DimmerUnit:
        """One emulated Modbus unit driving ``luminaires`` (one, or several on its registers):
        its level changes, in its map's order, split back into each luminaire's."""
        registers = tuple(r for lum in luminaires for r in lum.dimmer.register_addresses())
        spans, start = [], 0
        for lum in luminaires:
            spans.append((lum.name, start, start + len(lum.channels)))
            start += len(lum.channels)

        def on_levels(levels) -> None:
            for name, a, b in spans:
                self._on_unit_levels(name, levels[a:b])

        return DimmerUnit(on_levels, RegisterMap(channels=registers),
                          luminaires[0].max_level)

    def start(self) -> dict[str, str]:
        links: dict[tuple, list] = {}
        for lum in self.rig.luminaires:
            links.setdefault(lum.dimmer.link_key(), []).append(lum)
        for luminaires in links.values():
            units: dict[int, list] = {}
            for lum in luminaires:
                units.setdefault(lum.dimmer.device_id, []).append(lum)
            emulator = DimmerEmulator.bus(
                {unit: self._unit(lums) for unit, lums in units.items()},
                DimmerEmulator.parse_faults(self.faults.get("dimmer")))
            self._servers.append(emulator)
            first = luminaires[0].dimmer
            if first.driver == "modbus-tcp":
                self.ports[link_port_key(first)] = emulator.serve_tcp()
            else:
                self.ports[link_port_key(first)] = (emulator.serve_rtu() if first.baudrate is None
                                                    else emulator.serve_rtu(first.baudrate))
        for meter in self.rig.meters:
            emulator = CL200AEmulator(None, CL200AEmulator.parse_faults(self.faults.get("meter")),
                                      fast=True, heads=meter.head_numbers(),
                                      head_xyz=self.head_xyz(meter.name))
            server = emulator.serve()
            self._servers.append(server)
            self.ports[meter_port_key(meter.name)] = server.port
        self._serve_spectrometer()
        log.info("virtual room serving %s", self.ports)
        return dict(self.ports)
