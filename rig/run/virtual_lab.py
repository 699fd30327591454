"""The virtual lab: sim's physics behind the drivers' emulators, on real ptys and sockets.

- The dimmer emulator (a pymodbus server: loopback TCP, or RTU on a pty pair)
  reports each level change; the lab keeps the luminaire's current levels.
- The colour meter emulator (CL-200A protocol on a pty) asks the lab for XYZ
  at each trigger: the simulated luminaire's spectrum, read through the
  meter model's mismatched filters, plus its noise. The emulator encodes four
  significant digits and the low-luminance flag, as the protocol does.
- The spectroradiometer emulator (specbos protocol on a pty) asks the lab for
  a spectrum at each ``*init``: the luminaire's spectrum through the
  spectroradiometer model (bandwidth, offset, auto integration, noise), as the
  instrument is set to integrate (a fixed time, or automatic up to its ceiling).
- The emulators run in their fast mode: the same protocol and refusals as the
  strict, timed one the driver tests use, without wire or measurement time.

Everything it produces is SIMULATED: the identities it reports say so (the
meter's, which its protocol cannot tell, it declares: :attr:`VirtualLab.identities`)
and the store marks its runs virtual.

Determinism: noise is drawn from ``(seed, step index, repeat, instrument)``
and the time since switch-on is the step's place in the plan
(``warmup_s + (index + 1) * (settle_s + step_duration_s)``), so a run that is
killed and resumed stores exactly what an uninterrupted run stores. The lab
keeps the luminaire on across a resume. Waits cost no real time: the
runner's ``sleep`` is :meth:`VirtualLab.sleep`.
"""

from __future__ import annotations

import itertools
import logging
from collections.abc import Callable

import numpy as np

from drivers.cl200a_emulator import IDENTITY as METER_IDENTITY
from drivers.cl200a_emulator import CL200AEmulator
from drivers.dimmer_emulator import IDENTITY as DIMMER_IDENTITY
from drivers.dimmer_emulator import DimmerEmulator
from drivers.specbos_emulator import EmulatedMeasurement, Exposure, SpecbosEmulator
from rig.config.rigs import RigConfig
from rig.config.virtual_lab import VirtualLabConfig
from sim.colour.grid import CANONICAL_GRID, SpectralGrid
from sim.colour.tristimulus import spectra_to_XYZ_absolute
from sim.instruments.meter_model import round_significant

log = logging.getLogger(__name__)
INSTRUMENT_CODES = {"meter": 1, "spectrometer": 2}


class VirtualLab:
    """Start with :meth:`start`; its ports replace the rig's ``virtual`` ones."""

    def __init__(self, config: VirtualLabConfig, rig: RigConfig,
                 faults: dict[str, str] | None = None) -> None:
        self.config, self.rig = config, rig
        self.faults = faults or {}
        self.levels = np.zeros(4, dtype=np.int64)
        self.settle_s, self.warmup_s = 0.0, 0.0
        self._step: tuple[int, int] | None = None
        self._unplanned = itertools.count()
        self._servers: list = []
        self.ports: dict[str, str] = {}
        self.identities = {"dimmer": DIMMER_IDENTITY, "meter": METER_IDENTITY}
        self.meter_optics: Callable[[np.ndarray], np.ndarray] | None = None
        """Where the meter stands elsewhere than on the luminaire's axis (``rig tune
        --scene --sensor``): the luminaire's spectrum (:meth:`true_spectrum`) to the
        filtered XYZ (lx) the meter integrates there; None: on the axis."""

    # --- the physics, as the emulators ask for it --------------------------
    def _on_levels(self, levels) -> None:
        self.levels = np.asarray(levels, dtype=np.int64)

    def _rng(self, instrument: str) -> np.random.Generator:
        index, repeat = self._step if self._step is not None else (-1, next(self._unplanned))
        return np.random.default_rng([self.config.seed, index + 1, repeat,
                                      INSTRUMENT_CODES[instrument]])

    def time_on_s(self) -> float:
        index = self._step[0] if self._step is not None else 0
        return self.warmup_s + (index + 1) * (self.settle_s + self.config.step_duration_s)

    def true_spectrum(self) -> np.ndarray:
        """(W,) spectral irradiance the luminaire gives now, W/(m^2 nm), 380-780 nm at 1 nm."""
        return self.config.luminaire.spectra(self.levels[np.newaxis, :], self.time_on_s())[0]

    def meter_xyz(self) -> tuple[float, float, float]:
        """XYZ (lx) the meter displays: noisy, at the lab's ``[meter] digits``; through
        :attr:`meter_optics` when the meter stands in a room."""
        meter = self.config.meter
        spectrum = self.true_spectrum()
        filtered = meter.filtered_XYZ(spectrum) if self.meter_optics is None \
            else self.meter_optics(spectrum)
        XYZ = meter.add_noise(filtered, self._rng("meter"))[0]
        return tuple(float(v) for v in round_significant(XYZ, meter.digits))

    def spectrum(self, wavelength_nm: np.ndarray,
                 exposure: Exposure | None = None) -> EmulatedMeasurement:
        """One measurement of the model, as the instrument is set to integrate
        (``exposure``: a fixed time, or automatic up to a ceiling): values, the
        integration time, saturation."""
        model = self.config.spectrometer
        true = self.true_spectrum()
        fixed = exposure.integration_ms if exposure is not None else None
        measured = model.measure(true, self._rng("spectrometer"), integration_ms=fixed)
        if fixed is None and exposure is not None and \
                measured.integration_ms > exposure.max_integration_ms:
            # the instrument's ceiling is below the model's: it integrates at the ceiling
            # (the same noise draw, so the run stays deterministic)
            measured = model.measure(true, self._rng("spectrometer"),
                                     integration_ms=exposure.max_integration_ms)
        values = measured.values
        if not np.array_equal(wavelength_nm, CANONICAL_GRID.wavelengths_nm):
            # another configured range: the model's pixels, interpolated; none outside 380-780
            values = np.interp(wavelength_nm, CANONICAL_GRID.wavelengths_nm, values, 0.0, 0.0)
        return EmulatedMeasurement(values, measured.integration_ms, measured.saturated)

    def spectrum_XYZ(self, wavelength_nm: np.ndarray, values: np.ndarray):
        """What the instrument reports for ``*fetch:XYZ``: sim's integral of its spectrum."""
        grid = SpectralGrid(float(wavelength_nm[0]), float(wavelength_nm[-1]),
                            float(wavelength_nm[1] - wavelength_nm[0]))
        return tuple(float(v) for v in spectra_to_XYZ_absolute(values, grid)[0])

    # --- the runner's hooks --------------------------------------------------
    def begin_run(self, settle_s: float, warmup_s: float) -> None:
        self.settle_s, self.warmup_s = settle_s, warmup_s

    def begin_step(self, step) -> None:
        self._step = (step.index, step.repeat)

    def sleep(self, seconds: float) -> None:
        """Virtual time: waits are accounted in :meth:`time_on_s`, not slept."""

    # --- serving ---------------------------------------------------------------
    def start(self) -> dict[str, str]:
        dimmer = DimmerEmulator(self._on_levels, DimmerEmulator.parse_faults(
            self.faults.get("dimmer")), max_level=self.rig.dimmer.max_level,
            device_id=self.rig.dimmer.device_id)
        self._servers.append(dimmer)
        if self.rig.dimmer.driver == "modbus-tcp":
            self.ports["dimmer"] = dimmer.serve_tcp()
        else:
            baudrate = self.rig.dimmer.baudrate
            self.ports["dimmer"] = (dimmer.serve_rtu() if baudrate is None
                                    else dimmer.serve_rtu(baudrate=baudrate))
        if self.rig.meter is not None:
            emulator = CL200AEmulator(self.meter_xyz,
                                      CL200AEmulator.parse_faults(self.faults.get("meter")),
                                      fast=True)
            server = emulator.serve()
            self._servers.append(server)
            self.ports["meter"] = server.port
        self._serve_spectrometer()
        log.info("virtual lab serving %s", self.ports)
        return dict(self.ports)

    def _serve_spectrometer(self) -> None:
        """The spectroradiometer's emulator on a pty, if the rig has one."""
        if self.rig.spectrometer is not None:
            emulator = SpecbosEmulator(self.spectrum, SpecbosEmulator.parse_faults(
                self.faults.get("spectrometer")), tristimulus=self.spectrum_XYZ, fast=True)
            server = emulator.serve()
            self._servers.append(server)
            self.ports["spectrometer"] = server.port

    def stop(self) -> None:
        for server in reversed(self._servers):
            server.stop()
        self._servers.clear()

    def __enter__(self) -> VirtualLab:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
