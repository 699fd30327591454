"""The spectral renderer: scenes, full-spectrum diffuse transport, one transport per channel.

- :mod:`sim.render.scene`: the scene model (plain dataclasses);
- :mod:`sim.render.camera`: the pinhole camera and its rays;
- :mod:`sim.render.bsdf`: the materials' reflection models, one interface;
- :mod:`sim.render.lights`: luminaires as emission components, direct light;
- :mod:`sim.render.meshing`: shapes as triangles;
- :mod:`sim.render.distribution`: luminaires' angular distributions;
- :mod:`sim.render.bands`: spectral bands with exact colour weights;
- :mod:`sim.render.light_transport`: the methods' registry and dispatcher
  (:func:`solve_transport`), their settings and named qualities; the integrators:
  :mod:`sim.render.radiosity` (with its gather and :mod:`sim.render.refinement` near
  contacts), :mod:`sim.render.glossy` (the non-diffuse part), :mod:`sim.render.pathtrace`,
  apart from the pixel stage they share (:mod:`sim.render.pixel_stage`);
- :mod:`sim.render.solved`: the solved transport;
- :mod:`sim.render.cache_key`: its key, over the scene, the settings and every source that
  reaches it;
- :mod:`sim.render.radiance`: the scene as Radiance input, for cross-checks.

Every ray query goes through Embree (:mod:`sim.render.raytrace`).

Importing the package loads none of them (so ``from sim.render import meshing`` does not
pull in Embree and the transport): each name below is imported at its first use (PEP 562).
"""

from __future__ import annotations

import importlib

_EXPORTS = {"SolvedTransport": "sim.render.solved", "QUALITY": "sim.render.light_transport",
            "TRANSPORT_METHODS": "sim.render.light_transport",
            "TransportSettings": "sim.render.light_transport",
            "solve_transport": "sim.render.light_transport",
            "transport_settings": "sim.render.light_transport"}
"""Each public name and the module it lives in."""

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'sim.render' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value  # found once; later lookups do not come here
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
