"""The key of a solved transport: a hash of everything it depends on, code included.

A cached transport is served only under its key, so the key must change whenever the
transport would: the scene (geometry, materials with their joining rule, luminaires with
their distributions, camera, sensors), the settings and bands kept, and the code that
computes it. The code is not a hand-bumped version but the sources themselves
(:func:`code_digest`): every module of ``sim/render`` and every ``sim`` module they import,
followed through the imports (so an edit of ``sim/photometry``'s interpolation of an
intensity table, or of ``sim/colour``'s tables and their interpolation, makes another key),
the ray kernel's C source, and the versions of the packages whose numbers enter a transport
(colour-science's colour-matching functions, Embree's traversal, numpy).
"""

from __future__ import annotations

import ast
import functools
import hashlib
from importlib import metadata
from pathlib import Path

import numpy as np

SIM_ROOT = Path(__file__).resolve().parents[1]
"""The ``sim`` package folder: the sources of :func:`transport_sources` are found under it."""

TRANSPORT_PACKAGES = ("colour-science", "embreex", "numpy")
"""Packages whose numbers reach a transport; their versions enter :func:`code_digest`."""


def _imported_modules(path: Path) -> set[str]:
    """The dotted names of ``sim`` modules (or names in them) that a source imports,
    anywhere in it (imports inside functions too)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_bytes(), filename=str(path))):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names if a.name.split(".")[0] == "sim")
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module \
                and node.module.split(".")[0] == "sim":
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def _module_files(dotted: str, root: Path) -> list[Path]:
    """The files that importing ``dotted`` runs: each package's ``__init__.py`` on the way
    and the module itself (nothing for a dotted name that is a function or a class)."""
    parts = dotted.split(".")[1:]
    files = [root / "__init__.py"]
    folder = root
    for part in parts:
        if (folder / part / "__init__.py").is_file():
            folder = folder / part
            files.append(folder / "__init__.py")
        elif (folder / f"{part}.py").is_file():
            files.append(folder / f"{part}.py")
            break
        else:
            break
    return files


def transport_sources(root: Path | None = None) -> tuple[Path, ...]:
    """Every source that reaches a transport, sorted: the modules and C sources of
    ``sim/render`` and the ``sim`` modules they import, followed to the end."""
    root = SIM_ROOT if root is None else root
    render = root / "render"
    pending = [p for p in render.rglob("*.py") if "__pycache__" not in p.parts]
    seen = set(pending) | set(render.rglob("*.c"))
    while pending:
        for dotted in _imported_modules(pending.pop()):
            for file in _module_files(dotted, root):
                if file not in seen:
                    seen.add(file)
                    pending.append(file)
    return tuple(sorted(seen))


@functools.cache
def code_digest(root: Path | None = None) -> str:
    """SHA-256 of :func:`transport_sources` (by path and content) and the versions of
    :data:`TRANSPORT_PACKAGES`: part of :func:`transport_key`, so that a transport cached by
    other code (an older release, an edited checkout, another colour-science) is solved
    again, never served."""
    root = SIM_ROOT if root is None else root
    h = hashlib.sha256()
    for path in transport_sources(root):
        h.update(path.relative_to(root).as_posix().encode() + b"\0")
        h.update(path.read_bytes() + b"\0")
    for package in TRANSPORT_PACKAGES:
        try:
            version = metadata.version(package)
        except metadata.PackageNotFoundError:
            version = "absent"
        h.update(f"{package} {version}\0".encode())
    return h.hexdigest()


def transport_key(scene, settings, band_keep) -> str:
    """The hash of everything a solved transport depends on: the code
    (:func:`code_digest`), geometry, materials (with the rule that joined a scene table's
    points, and a non-diffuse material's model and parameters), luminaires (their
    distributions and fixtures), camera, sensors, settings and bands kept."""
    from sim.render.glossy import glossy_key_parts
    from sim.render.scene import AreaLuminaire
    from sim.render.solved import digest

    parts = [scene.name, f"code {code_digest()}"]
    for m in scene.materials:
        parts += [m.name, m.reflectance, _interpolation(m.table)]
        if not m.is_diffuse:  # a diffuse material keys as it always did
            parts += [m.model, m.roughness, m.ior, m.eta, m.k, m.metal, m.thin]
    for s in scene.surfaces:
        parts += [s.name, s.triangles, s.material, s.one_sided]
    for lum in scene.luminaires:
        e = lum.emission
        parts += [type(lum).__name__, lum.name, lum.distribution.key(),
                  e.spectrum if isinstance(e.spectrum, str) else np.asarray(e.spectrum), e.scale,
                  _interpolation(e.table), e.fixture]
        if isinstance(lum, AreaLuminaire):
            parts += [lum.corners, lum.normal]
        else:
            parts += [lum.position, lum.axis, lum.reference]
    c = scene.camera
    if c is not None and settings.image:
        parts += [c.position, c.look_at, c.up, c.fov_deg, c.width, c.height]
    for s in scene.sensors:
        parts += [s.name, s.position, s.normal]
    parts += [sorted(settings.key_fields().items()), np.asarray(band_keep)]
    parts += glossy_key_parts(scene, settings)
    return digest(*parts)


def _interpolation(table) -> str:
    """A scene table's joining rule for the key ("" for a spectrum given on the grid)."""
    return "" if table is None else table.interpolation
