"""Transport methods behind one registry and one dispatcher, and their settings.

:data:`TRANSPORT_METHODS` holds the methods of the interreflected light:

- ``radiosity`` (the default): deterministic-looking and low-noise for
  diffuse interiors; form factors cast through Embree, a banded solve, a
  final gather (:mod:`sim.render.radiosity`);
- ``pathtrace``: full spectrum at 1 nm, unbiased, noisier; for validation
  and for what radiosity's patches cannot resolve (:mod:`sim.render.pathtrace`).

Both share everything else, done by :func:`solve_transport`: the sensors, and the pixel
stage (:mod:`sim.render.pixel_stage`: the camera's first hits, the emitted light seen, the
direct light at 1 nm with shadow rays, the glossy part of :mod:`sim.render.glossy`); both
give a :class:`~sim.render.solved.SolvedTransport`.

What a scene does not need is skipped: pixels whose ray leaves the scene or
lands on a black side get no shadow or gather ray; patches of black
materials get no radiosity; bounces stop when the last one adds less than
``bounce_tolerance``; with ``image=False`` only the sensors are solved;
with ``band_tolerance > 0`` bands the emitted spectra barely reach are
dropped (see :func:`sim.render.bands.negligible_bands` for the bound).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from sim.errors import RenderError
from sim.render.bands import SpectralBands, negligible_bands
from sim.render.cache_key import transport_key
from sim.render.geometry import Geometry, compile_scene
from sim.render.glossy import (
    CameraGlossy,
    GlossyContext,
    has_glossy,
)
from sim.render.lights import (
    components_of,
    direct_irradiance,
)
from sim.render.pathtrace import PathIndirect
from sim.render.pixel_stage import kept_columns, pixel_chunks
from sim.render.radiosity import RadiosityIndirect
from sim.render.scene import Scene
from sim.render.solved import ComponentTransport, SolvedTransport

TRANSPORT_METHODS = {"radiosity": RadiosityIndirect, "pathtrace": PathIndirect}
"""Methods of the interreflected light, by name."""


@dataclass(frozen=True)
class TransportSettings:
    """How much work a solve does. Counts are per camera sample unless said otherwise."""

    method: str = "radiosity"
    bands: int = 40
    patches_per_extent: float = 24.0
    patch_size_m: float | None = None
    form_factor_rays: int = 128
    spp: int = 4
    shadow_rays: int = 16
    gather_rays: int = 16
    sensor_shadow_rays: int = 4096
    sensor_gather_rays: int = 16384
    bounce_tolerance: float = 1e-4
    refine_contacts: bool = True  # radiosity's gather near concave contacts (refinement.py)
    band_tolerance: float = 0.0
    max_depth: int = 100
    image: bool = True
    seed: int = 1
    threads: int | None = None
    glossy_rays: int = 8
    glossy_depth: int = 8
    glossy_patch_rays: int = 512

    def __post_init__(self):
        if self.method not in TRANSPORT_METHODS:
            raise RenderError(f"transport method {self.method!r}: allowed are "
                              f"{', '.join(TRANSPORT_METHODS)}")
        for key in ("bands", "form_factor_rays", "spp", "shadow_rays", "gather_rays",
                    "sensor_shadow_rays", "sensor_gather_rays", "max_depth", "glossy_rays",
                    "glossy_depth", "glossy_patch_rays"):
            value = getattr(self, key)
            if int(value) != value or value < 1:
                raise RenderError(f"{key} = {value!r}: expected a whole number >= 1")
        if not 0 < self.bounce_tolerance < 1:
            raise RenderError(f"bounce_tolerance = {self.bounce_tolerance}: expected 0 < t < 1")
        if not 0 <= self.band_tolerance < 1:
            raise RenderError(f"band_tolerance = {self.band_tolerance}: expected 0 <= t < 1")
        if not self.patches_per_extent > 0:
            raise RenderError(f"patches_per_extent = {self.patches_per_extent}: expected > 0")

    @property
    def band_count(self) -> int:
        """The path tracer carries every 1 nm sample; radiosity ``bands``."""
        return 401 if self.method == "pathtrace" else int(self.bands)

    def key_fields(self) -> dict:
        fields = asdict(self)
        fields.pop("threads")
        # the glossy part's own fields enter the key only where a scene has a non-diffuse
        # material (sim.render.glossy.glossy_key_parts): a diffuse scene keeps its key
        for key in ("glossy_rays", "glossy_depth", "glossy_patch_rays"):
            fields.pop(key)
        if not fields["refine_contacts"]:  # off, the solve is the one before it existed
            fields.pop("refine_contacts")
        return fields


QUALITY = {
    "draft": TransportSettings(spp=1, shadow_rays=16, gather_rays=16, form_factor_rays=64,
                               patches_per_extent=16, sensor_shadow_rays=1024,
                               sensor_gather_rays=4096, bounce_tolerance=1e-3,
                               glossy_rays=2, glossy_patch_rays=64, refine_contacts=False),
    "normal": TransportSettings(),
    "high": TransportSettings(spp=16, shadow_rays=16, gather_rays=32, form_factor_rays=256,
                              patches_per_extent=40, glossy_patch_rays=2048),
}
"""Named settings for the CLI's ``--quality``; ``rig bench render`` measures each."""


def transport_settings(quality: str = "normal", **overrides) -> TransportSettings:
    """The settings of a named quality, with some fields replaced."""
    if quality not in QUALITY:
        raise RenderError(f"quality {quality!r}: allowed are {', '.join(QUALITY)}")
    return replace(QUALITY[quality], **overrides)


SENSOR_GLOSSY_RAYS = 16
"""A sensor's rays through non-diffuse surfaces, in gather rays: a luminaire's image in a
mirror (Dirac: no next-event estimation) is met by a few in a thousand of them, and a
sensor's reading should hold to 1 %; a few sensors make them cheap."""

def solve_transport(scene: Scene, settings: TransportSettings | None = None, *,
                    channel_spectra=None, progress=None,
                    geometry: Geometry | None = None) -> SolvedTransport:
    """Solve the transport of ``scene`` for every component, once for all patterns.

    Parameters
    ----------
    scene : the scene.
    settings : how much work; default :data:`QUALITY` ``"normal"``.
    channel_spectra : (C, W) the channels' spectra at full, needed only when
        ``settings.band_tolerance > 0`` and the scene uses ``"channels"``.
    progress : optional ``callable(stage: str, done: int, total: int)``.
    geometry : a compiled scene to reuse (its patch size must match).

    Returns
    -------
    SolvedTransport, keyed by :func:`transport_key`.
    """
    settings = settings or TransportSettings()
    started = time.perf_counter()
    report = progress or (lambda stage, done, total: None)
    rng = np.random.default_rng(settings.seed)
    bands = SpectralBands(settings.band_count)
    components = components_of(scene)

    if settings.band_tolerance > 0:
        spectra = []
        for comp in components:
            if isinstance(comp.spectrum, str):
                if channel_spectra is None:
                    raise RenderError("band_tolerance > 0 with spectrum = \"channels\": pass "
                                      "the channels' spectra to choose the bands")
                spectra.extend(np.atleast_2d(channel_spectra))
            else:
                spectra.append(comp.spectrum)
        rho_max = max((float(m.reflectance.max()) for m in scene.materials), default=0.0)
        keep, bound = negligible_bands(np.array(spectra), bands, rho_max,
                                       settings.band_tolerance)
    else:
        keep, bound = np.ones(bands.count, bool), 0.0

    if geometry is None:
        geometry = compile_scene(scene, settings.patch_size_m, settings.threads,
                                 settings.patches_per_extent)
    rays_before = geometry.tracer.rays_traced
    tracing_before = geometry.tracer.seconds_tracing
    report("patches", 0, 1)
    glossy_ctx = None
    if has_glossy(scene):
        if settings.method != "radiosity":
            raise RenderError(f"scene {scene.name!r}: non-diffuse materials need transport "
                              f"method \"radiosity\"; {settings.method!r} is diffuse only")
        glossy_ctx = GlossyContext(scene, geometry, bands, keep, settings)
    method = TRANSPORT_METHODS[settings.method](geometry, scene, components, settings, bands,
                                                keep, rng, progress, glossy=glossy_ctx)
    report("patches", 1, 1)
    t_patches = time.perf_counter() - started
    columns = np.concatenate([[0], 1 + np.flatnonzero(keep)])

    # sensors: many rays each, for the meter's accuracy
    sensor_coef = [np.zeros((len(scene.sensors), columns.size)) for _ in components]
    if scene.sensors:
        points = np.stack([s.position for s in scene.sensors])
        normals = np.stack([s.normal for s in scene.sensors])
        for k, comp in enumerate(components):
            sensor_coef[k][:, 0] = direct_irradiance(geometry, scene, comp, points, normals,
                                                     settings.sensor_shadow_rays, rng)
        indirect = method(points, normals, settings.sensor_gather_rays, rng)
        for k in range(len(components)):
            sensor_coef[k][:, 1:] = indirect[k][:, kept_columns(indirect[k], keep)]
        if glossy_ctx is not None:
            extra = method.through_glossy(points, normals,
                                          SENSOR_GLOSSY_RAYS * settings.sensor_gather_rays, rng)
            for k in range(len(components)):
                sensor_coef[k][:, 1:] += extra[k]
    t_sensors = time.perf_counter() - started - t_patches

    camera = scene.camera if settings.image else None
    width, height = (camera.width, camera.height) if camera is not None else (0, 0)
    frags = [[] for _ in components]
    emission = [np.zeros(width * height, np.float32) for _ in components]
    counts = {"samples": 0, "background": 0, "black": 0}
    if camera is not None:
        glossy = None if glossy_ctx is None else CameraGlossy(glossy_ctx, method, components,
                                                              settings.spp)
        for chunk in pixel_chunks(scene, settings, geometry, components, method, columns,
                                   keep, rng, report, glossy):
            keys, coefs, seen, chunk_counts, pixels = chunk
            for key in counts:
                counts[key] += chunk_counts[key]
            for c in range(len(components)):
                frags[c].append((keys, coefs[c]))
                if seen[c] is not None:
                    emission[c][pixels] = seen[c]
        report("pixels", height, height)

    # every component has the same fragments (the chunks' keys): one order, by material
    if frags and frags[0]:
        keys = np.concatenate([f[0] for f in frags[0]])
        order = np.argsort((keys >> 32).astype(np.int16), kind="stable")
        fp = (keys % (1 << 32)).astype(np.int32)[order]
        fm = (keys >> 32).astype(np.int16)[order]
    else:
        order = None
        fp, fm = np.zeros(0, np.int32), np.zeros(0, np.int16)
    solved_components = []
    for k, comp in enumerate(components):
        if order is not None:
            fc = np.concatenate([f[1] for f in frags[k]])[order]
            frags[k] = None  # its chunks are in fc now: at most one component held twice
        else:
            fc = np.zeros((0, columns.size), np.float32)
        solved_components.append(ComponentTransport(
            comp.key, comp.spectrum, comp.photometric, fp, fm, fc, emission[k], sensor_coef[k],
            comp.fixture))
    elapsed = time.perf_counter() - started
    stats = {"seconds": elapsed, "seconds_patches": t_patches, "seconds_sensors": t_sensors,
             "rays": int(geometry.tracer.rays_traced - rays_before),
             "seconds_tracing": geometry.tracer.seconds_tracing - tracing_before,
             "band_error_bound": bound, "bands_kept": int(keep.sum()),
             "tracer": geometry.tracer.executor,
             "triangles": int(geometry.triangles.shape[0]), **counts, **method.stats}
    return SolvedTransport(
        key=transport_key(scene, settings, keep), method=settings.method,
        band_count=bands.count, band_keep=keep, reflectances=geometry.reflectances,
        material_names=geometry.material_names, width=width, height=height,
        sensor_names=tuple(s.name for s in scene.sensors), components=solved_components,
        stats=stats)
