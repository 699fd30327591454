"""The scene as Radiance input, for cross-checks against Radiance's ``rtrace``.

Radiance carries three colour channels. To compare spectral results, the
spectrum is cut into groups of three bands, and each group becomes one
Radiance scene whose red, green and blue channels are those three bands:

- a light source's channel value is its radiance weighted by ``ybar`` over the
  band, ``sum_b S ybar dl`` (a point source becomes a small sphere of that
  radiance times ``I / (pi r^2)``);
- a material's channel value is its reflectance averaged over the band with
  the same weight ``S ybar``;

so that ``K_m`` times the sum of every channel of every group's ``rtrace -I``
result is the illuminance in lx (the direct light exactly, the interreflected
light up to the band average of reflectance).

A point luminaire with a photometric file becomes what Radiance's ``ies2rad``
makes of the same file (its ``brightdata`` of the candela table on a small
sphere, given to :func:`scene_to_radiance` as text, with the file's data file
beside it): the function is turned into the scene by ``-rx -ry -rz -t`` at the
end of its arguments (:func:`xform_rotation`, from the orientation the renderer
uses) and the light's colour is set per band, so the cross-check reads the
file and places it independently of :mod:`sim.photometry`.

The geometry is written as ``polygon`` primitives with ``plastic`` (no
specular part) and ``light`` materials; a scene with a non-diffuse material is refused:
Radiance's ``plastic``/``metal`` lobes (Ward's) and ``glass`` (polarised) are other models
than Mitsuba's roughplastic, roughconductor and thindielectric, so a cross-check through
them would compare different BSDFs; one-sided surfaces keep their
winding (Radiance's polygon normal follows the right-hand rule, as ours).

References
----------
Ward Larson, G., Shakespeare, R. (1998). Rendering with Radiance. Morgan
Kaufmann, ch. 1 and the reference manual (primitives ``polygon``,
``sphere``, materials ``plastic``, ``light``).
"""

from __future__ import annotations

import re

import numpy as np

from sim.colour.datasets import cmfs_on
from sim.colour.grid import CANONICAL_GRID
from sim.errors import RenderError
from sim.render.bands import SpectralBands
from sim.render.distribution import PHOTOMETRIC_TO_RENDER, PhotometricDistribution
from sim.render.lights import components_of
from sim.render.scene import AreaLuminaire, PointLuminaire, Scene

POINT_RADIUS_FRACTION = 1e-3
"""A point source's sphere radius as a fraction of the scene's extent."""
WHITE_EFFICACY = 179.0
"""lm/W of Radiance's white light: ``ies2rad`` writes candelas divided by it."""


def photometric_rotation(lum: PointLuminaire) -> np.ndarray:
    """(3, 3) ``R``, world = R @ photometric local, of a luminaire placed by the renderer's
    frame (rows x, y, z; see :func:`sim.render.distribution.photometric_frame`)."""
    return (lum.frame() * PHOTOMETRIC_TO_RENDER[:, None]).T


def xform_rotation(R: np.ndarray) -> str:
    """Radiance's ``-rx a -ry b -rz c`` (applied in that order: ``R = Rz Ry Rx``) of a
    rotation matrix, degrees.

    >>> c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    >>> xform_rotation(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]))
    '-rx 0 -ry -0 -rz 30'
    """
    R = np.asarray(R, dtype=np.float64)
    b = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    if abs(R[2, 0]) < 1 - 1e-12:
        a, c = np.arctan2(R[2, 1], R[2, 2]), np.arctan2(R[1, 0], R[0, 0])
    else:  # gimbal lock: put the whole turn about z into x
        a, c = np.arctan2(-R[1, 2], R[1, 1]), 0.0
    return " ".join(f"-r{axis} {np.degrees(v):.12g}" for axis, v in zip("xyz", (a, b, c),
                                                                          strict=True))


_BRIGHTDATA = re.compile(r"^'?void'?\s+brightdata\s+\S+\s*\n\s*(\d+)\s+(.*?)\s*\n\s*0\s*\n"
                         r"\s*(\d+)\s+([^\n]*)\n", re.M)


def _ies2rad_source(text: str, index: int, lum: PointLuminaire, colour, radius: float) -> str:
    """The luminaire ``ies2rad`` wrote (``text``), placed and coloured: its brightdata's
    function turned by the luminaire's rotation, on a sphere at its position."""
    found = _BRIGHTDATA.search(text)
    if found is None:
        raise RenderError(f"luminaire {lum.name!r}: no brightdata in the ies2rad output")
    strings = found.group(2).split()
    reals = found.group(4).split()
    if int(found.group(1)) != len(strings) or int(found.group(3)) != len(reals):
        raise RenderError(f"luminaire {lum.name!r}: ies2rad's brightdata does not parse")
    rotation = xform_rotation(photometric_rotation(lum)).split()
    strings += rotation
    # ies2rad's multiplier is 1 / (pi r_ies^2) for its own sphere; ours has another radius
    radius_ies = float(re.search(r"sphere\s+\S+\s*\n\s*0\s*\n\s*0\s*\n\s*4\s+\S+\s+\S+\s+"
                                 r"\S+\s+(\S+)", text).group(1))
    multiplier = float(reals[-1]) * (radius_ies / radius) ** 2
    reals = reals[:-1] + [f"{multiplier:.9g}"]
    p = lum.position
    return (f"void brightdata d{index}\n{len(strings)} {' '.join(strings)}\n0\n"
            f"{len(reals)} {' '.join(reals)}\n"
            f"d{index} light l{index}\n0\n0\n3 {colour[0]:.9g} {colour[1]:.9g} "
            f"{colour[2]:.9g}\n"
            f"l{index} sphere s{index}\n0\n0\n4 {p[0]:.9g} {p[1]:.9g} {p[2]:.9g} {radius:.9g}\n")


def _polygon(name: str, material: str, vertices: np.ndarray) -> str:
    coords = " ".join(f"{x:.9g}" for x in vertices.reshape(-1))
    return f"{material} polygon {name}\n0\n0\n{vertices.size} {coords}\n"


def scene_to_radiance(scene: Scene, spectra, bands: int = 9, ies2rad: dict | None = None
                      ) -> list[str]:
    """Radiance scene texts, one per group of three bands (``bands`` a multiple of 3).

    ``spectra`` gives each emission component's (W,) spectrum per unit weight
    (:meth:`SolvedTransport.component_spectra` order, that of
    :func:`sim.render.lights.components_of`). ``ies2rad`` maps the index of each point
    luminaire with a photometric file to the text ``ies2rad -dm`` wrote for that file
    (its data file must be where Radiance finds it when the scene is compiled).
    """
    if bands % 3:
        raise RenderError(f"bands = {bands}: expected a multiple of 3 (Radiance has 3 channels)")
    for material in scene.materials:
        if not material.is_diffuse:
            raise RenderError(
                f"material {material.name!r}: model {material.model!r} is not written for "
                "Radiance (its plastic and metal lobes are Ward's, not GGX, and its glass is "
                "polarised: a cross-check would compare other BSDFs); allowed models: diffuse")
    grid = CANONICAL_GRID
    split = SpectralBands(bands, grid)
    ybar = cmfs_on(grid)[:, 1] * grid.step_nm
    components = components_of(scene)
    total = sum(np.asarray(S) for S in spectra)
    light_weight = split.sums(total * ybar)  # the band's luminous weight of all sources
    weight = np.where(light_weight > 0, light_weight, 1.0)
    rho = np.stack([m.reflectance for m in scene.materials]) if scene.materials else None
    rho_band = (split.sums(rho * total * ybar) / weight) if rho is not None else None
    points = np.concatenate([s.triangles.reshape(-1, 3) for s in scene.surfaces])
    extent = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))

    texts = []
    for group in range(bands // 3):
        channels = slice(3 * group, 3 * group + 3)
        lines = []
        for i in range(len(scene.materials)):
            r, g, b = np.clip(rho_band[i, channels], 0.0, 1.0)
            lines.append(f"void plastic m{i}\n0\n0\n5 {r:.9g} {g:.9g} {b:.9g} 0 0\n")
        for k, comp in enumerate(components):
            band_radiance = split.sums(np.asarray(spectra[k]) * ybar)[channels]
            for index, w in zip(comp.luminaires, comp.weights, strict=True):
                lum = scene.luminaires[index]
                if isinstance(lum.distribution, PhotometricDistribution):
                    if not isinstance(lum, PointLuminaire) or index not in (ies2rad or {}):
                        raise RenderError(f"luminaire {lum.name!r}: a photometric point "
                                          "luminaire needs its ies2rad output; area ones "
                                          "are not written for Radiance")
                    # ies2rad's data are cd / 179 of the file; ours emit I / I_axis per unit
                    colour = (WHITE_EFFICACY * band_radiance * w
                              / lum.distribution.table.axis_intensity_cd)
                    lines.append(_ies2rad_source(ies2rad[index], index, lum, colour,
                                                 POINT_RADIUS_FRACTION * extent))
                elif isinstance(lum, PointLuminaire):
                    radius = POINT_RADIUS_FRACTION * extent
                    value = band_radiance * w / (np.pi * radius**2)
                    p = lum.position
                    lines.append(f"void light l{index}\n0\n0\n3 {value[0]:.9g} {value[1]:.9g} "
                                 f"{value[2]:.9g}\n")
                    lines.append(f"l{index} sphere s{index}\n0\n0\n4 {p[0]:.9g} {p[1]:.9g} "
                                 f"{p[2]:.9g} {radius:.9g}\n")
                elif isinstance(lum, AreaLuminaire):
                    value = band_radiance * w
                    lines.append(f"void light l{index}\n0\n0\n3 {value[0]:.9g} {value[1]:.9g} "
                                 f"{value[2]:.9g}\n")
                    corners = lum.corners
                    n = np.cross(corners[1] - corners[0], corners[2] - corners[0])
                    if n @ lum.normal < 0:
                        corners = corners[::-1]
                    lines.append(_polygon(f"q{index}", f"l{index}", corners))
        for s_index, surface in enumerate(scene.surfaces):
            for t, (tri, m) in enumerate(zip(surface.triangles, surface.material, strict=True)):
                area = np.linalg.norm(np.cross(tri[1] - tri[0], tri[2] - tri[0]))
                if area > 0:
                    lines.append(_polygon(f"s{s_index}_{t}", f"m{m}", tri))
        texts.append("".join(lines))
    return texts


def sensor_rays(scene: Scene, offset: float = 1e-4) -> str:
    """``rtrace -I`` input: one ``x y z dx dy dz`` line per sensor."""
    lines = []
    for s in scene.sensors:
        p = s.position + offset * s.normal
        lines.append(" ".join(f"{v:.9g}" for v in (*p, *s.normal)))
    return "\n".join(lines) + "\n"
