"""The virtual lab's physics parameters: one TOML (``rig/builtin/virtual_lab.toml``), validated.

Every key maps onto a parameter of :mod:`sim.instruments.luminaire`,
:mod:`sim.instruments.spectroradiometer_model` or :mod:`sim.instruments.meter_model`, or
says where the lab's luminaire and instruments are: the luminaire's light distribution
(``luminaire.photometry``, a photometric file) and the instruments' distance on its axis
(``instruments.distance_m``); ``docs/virtual-lab.md`` says what each does.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

from rig.builtin import builtin_file
from rig.config.toml import TomlSection, parse_toml, read_toml
from rig.errors import InputError
from sim.instruments.channels import CHANNELS
from sim.instruments.luminaire import LedChannel, Luminaire, LuminaireSpread
from sim.instruments.meter_model import FilterMismatch, TristimulusMeter
from sim.instruments.spectroradiometer_model import SpectroradiometerModel

CHANNEL_KEYS = ("name", "peak_nm", "half_width_nm", "peak_irradiance", "gamma",
                "electrical_power_W", "droop_per_K", "shift_nm_per_K", "broadening_nm_per_K")
LUMINAIRE_KEYS = ("own_K_per_W", "shared_K_per_W", "warmup_tau_s")
SPREAD_KEYS = tuple(f.name for f in fields(LuminaireSpread))
PHOTOMETRIC_SUFFIXES = (".ies", ".ldt")
SPECTROMETER_KEYS = tuple(f.name for f in fields(SpectroradiometerModel) if f.name != "grid")
METER_KEYS = ("filter_shift_nm", "filter_tilt_per_100nm", "noise_floor_lx", "relative_noise",
              "digits")


@dataclass(frozen=True)
class VirtualLabConfig:
    seed: int
    step_duration_s: float
    luminaire: Luminaire
    spectrometer: SpectroradiometerModel
    meter: TristimulusMeter
    toml_text: str
    distance_m: float | None = None
    """On-axis distance of the spectroradiometer and the meter from the luminaire (m); the
    channels' ``peak_irradiance`` is read there. None in a lab file of before issue 11."""
    photometry: str | None = None
    """The luminaire's photometric file: a name in ``rig/builtin/photometry/`` or a path
    (relative to the lab file it was read from); see :meth:`photometry_path`."""
    folder: Path | None = None
    """The folder of the lab file, when read from one (relative ``photometry`` paths)."""
    source: str = "rig/builtin/virtual_lab.toml"
    """Where the parameters came from, as messages name it."""
    spread: LuminaireSpread = LuminaireSpread()
    """How the luminaires of a rig of several differ (``luminaire.spread``)."""

    def photometry_path(self) -> Path | None:
        """Where :attr:`photometry` is: beside the lab file, else built in; None if unset."""
        return None if self.photometry is None else \
            _photometry_path(self.photometry, self.folder)


def builtin_photometry() -> tuple[str, ...]:
    """Names of the photometric files shipped with the package (``rig/builtin/photometry``)."""
    return tuple(sorted(p.name for p in builtin_file("photometry").iterdir()
                        if p.name.lower().endswith(PHOTOMETRIC_SUFFIXES)))


def _photometry_path(name: str, folder: Path | None) -> Path:
    if folder is not None and (folder / name).is_file():
        return folder / name
    if Path(name).is_absolute():
        return Path(name)
    return Path(str(builtin_file("photometry", name)))


def default_config_text() -> str:
    return builtin_file("virtual_lab.toml").read_text(encoding="utf-8")


def load_virtual_lab(path: str | Path | None = None) -> VirtualLabConfig:
    """The built-in parameters, or those of the TOML file at ``path``."""
    if path is None:
        text = default_config_text()
        config = virtual_lab_from_toml(text, "rig/builtin/virtual_lab.toml")
    else:
        text, data = read_toml(Path(path))
        config = virtual_lab_from_toml(text, path, data, folder=Path(path).parent)
    _check_photometry(config)
    return config


def _check_photometry(config: VirtualLabConfig) -> None:
    """A lab read from a file must name a photometric file that reads (a lab from a run's
    record is taken as it was: its file is needed only to render, not to measure)."""
    if config.photometry is None:
        return
    from sim.errors import SimError
    from sim.photometry import read_photometry

    where = config.photometry_path()
    source = config.source
    if not where.is_file():
        raise InputError(f"{source}: key 'luminaire.photometry': {config.photometry!r}: no "
                         f"such file beside the lab file, and not a built-in one (built-in: "
                         f"{', '.join(builtin_photometry())})")
    try:
        read_photometry(where)
    except SimError as error:
        raise InputError(f"{source}: key 'luminaire.photometry': {config.photometry!r} does "
                         f"not load: {error}") from None


def _numbers(section: TomlSection, keys, low: float = 0.0) -> dict:
    return {key: float(section.number(key, low)) for key in keys}


def _triple(section: TomlSection, key: str) -> tuple[float, float, float]:
    value = section.data.get(key)
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in value)):
        raise section.error(key, f"{value!r} is not allowed; expected three numbers [X, Y, Z]")
    return tuple(float(v) for v in value)


def virtual_lab_from_toml(text: str, source, data: dict | None = None,
                          folder: Path | None = None) -> VirtualLabConfig:
    top = TomlSection(source, parse_toml(text, source) if data is None else data)
    top.only(("seed", "step_duration_s", "luminaire", "instruments", "spectrometer", "meter"))
    seed = top.integer("seed", 0)
    step_duration_s = float(top.number("step_duration_s", 0.0, unit="s"))

    lum = top.table("luminaire")
    lum.only((*LUMINAIRE_KEYS, "channels", "photometry", "spread"))
    spread = LuminaireSpread()
    if lum.has("spread"):
        table = lum.table("spread")
        table.only(SPREAD_KEYS)
        spread = LuminaireSpread(**{k: float(table.number(k, 0.0, high=0.5 if k != "peak_nm"
                                                             else 10.0))
                                    for k in SPREAD_KEYS if table.has(k)})
    photometry = None
    if lum.has("photometry"):
        photometry = lum.string("photometry")
        if not photometry.lower().endswith(PHOTOMETRIC_SUFFIXES):
            raise lum.error("photometry", f"{photometry!r} is not allowed; expected an IES "
                                          "(.ies) or EULUMDAT (.ldt) file")
    distance_m = None
    if top.has("instruments"):
        instruments = top.table("instruments")
        instruments.only(("distance_m",))
        distance_m = instruments.number("distance_m", 0.0, low_open=True, unit="m")
    raw_channels = lum.data.get("channels")
    if not isinstance(raw_channels, list) or not raw_channels:
        raise lum.error("channels", "expected one [[luminaire.channels]] table per channel")
    channels = []
    for i, raw in enumerate(raw_channels):
        if not isinstance(raw, dict):
            raise lum.error(f"channels[{i}]", "expected a table")
        section = TomlSection(source, raw, f"luminaire.channels[{i}]")
        section.only(CHANNEL_KEYS)
        name = section.choice("name", CHANNELS)
        values = _numbers(section, CHANNEL_KEYS[1:])
        channels.append(LedChannel(name=name, **values))
    names = tuple(c.name for c in channels)
    if names != CHANNELS:
        raise lum.error("channels", f"channels {', '.join(names)}: expected R, G, B, Y in that "
                                    "order, one table each")
    luminaire = Luminaire(tuple(channels), **_numbers(lum, LUMINAIRE_KEYS))

    spec = top.table("spectrometer")
    spec.only(SPECTROMETER_KEYS)
    spectrometer = SpectroradiometerModel(**{
        # a wavelength scale may be off either way; every other quantity is non-negative
        k: float(spec.number(k, -50.0 if k == "wavelength_offset_nm" else 0.0))
        for k in SPECTROMETER_KEYS if spec.has(k)
    })

    meter = meter_from_section(top.table("meter"))
    return VirtualLabConfig(seed, step_duration_s, luminaire, spectrometer, meter, text,
                            distance_m, photometry, folder, str(source), spread)


def meter_from_section(met: TomlSection) -> TristimulusMeter:
    """A ``[meter]`` table: the filters' mismatch, digits and noise."""
    met.only(METER_KEYS)
    return TristimulusMeter(
        FilterMismatch(_triple(met, "filter_shift_nm"), _triple(met, "filter_tilt_per_100nm")),
        # the CL-200A protocol carries four significant digits: more cannot reach the driver
        digits=met.integer("digits", 1, 4, default=4),
        noise_floor_lx=float(met.number("noise_floor_lx", 0.0, default=0.0)),
        relative_noise=float(met.number("relative_noise", 0.0, default=0.0)),
    )


def check_campaign_lab(campaign, config: VirtualLabConfig) -> None:
    """A campaign that states its spectroradiometer's distance must state the lab's: the
    virtual lab's readings are those at ``instruments.distance_m``."""
    stated = campaign.spectrometer_distance_m
    if stated is None or config.distance_m is None:
        return
    if abs(stated - config.distance_m) > 1e-9 * config.distance_m:
        raise InputError(
            f"{campaign.source}: key 'spectrometer_distance_m': {stated:g} m contradicts the "
            f"virtual lab, whose spectroradiometer is at {config.distance_m:g} m "
            f"({config.source}, key 'instruments.distance_m'); allowed values: "
            f"{config.distance_m:g}, or leave the key out")
