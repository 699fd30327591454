"""Luminaires in the transport: emission components and direct light with shadow rays.

The transport is linear in the emitted spectrum, so it is solved per
*component*: the luminaires that share one spectrum (the ``"channels"``
luminaires of one fixture share its pattern; those naming no fixture share the
one pattern, fixture None) and one kind of level (photometric or absolute).
Within a component each luminaire has a geometric weight ``w``: its emission
per unit of the component's spectrum is ``w f(omega)``. For a photometrically
scaled component the spectrum is taken per photometric unit
(``S / (K_m sum S ybar dl)``) and ``w = value / G`` with ``G`` the quantity
for ``f``: ``f(normal)`` (luminance), ``f(axis)`` (intensity), ``A integral
f cos domega`` (area flux) or ``integral f domega`` (point flux). An absolute
component has ``w = 1``, except ``"channels"`` on an area source: its spectrum is the
axis intensity (see :mod:`sim.render.scene`), so ``w = 1 / A``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from sim.colour.datasets import K_M_LM_PER_W, cmfs_on
from sim.colour.grid import CANONICAL_GRID
from sim.errors import SceneError
from sim.render.distribution import Isotropic
from sim.render.geometry import Geometry
from sim.render.sampling import stratified
from sim.render.scene import AreaLuminaire, PointLuminaire, Scene


@dataclass(frozen=True)
class Component:
    """Luminaires sharing one spectrum: ``spectrum`` is ``"channels"`` or (W,); ``fixture``
    the rig luminaire whose levels a ``"channels"`` component takes (None: the shared
    pattern, and always for a fixed spectrum)."""

    key: str
    spectrum: object
    photometric: bool
    luminaires: tuple[int, ...]
    weights: tuple[float, ...]
    fixture: str | None = None

    def factor(self, full_spectrum=None) -> float:
        """The scalar the spectrum is multiplied by: 1 when absolute, else one over the
        photometric sum of the full pattern (channels) or of the fixed spectrum."""
        if not self.photometric:
            return 1.0
        if isinstance(self.spectrum, str):
            if full_spectrum is None:
                raise SceneError("the scene uses spectrum = \"channels\": a channel "
                                 "characterisation and a pattern are needed to render it")
            reference = full_spectrum
        else:
            reference = self.spectrum
        Y = photometric_sum(reference)
        if not Y > 0:
            raise SceneError("a photometrically scaled source has a spectrum with no luminous "
                             "power (sum S ybar = 0): its level cannot be set")
        return 1.0 / Y

    def spectrum_for(self, pattern_spectrum=None, full_spectrum=None) -> np.ndarray:
        """The (W,) spectrum per unit weight: the pattern's (channels) or the fixed one,
        times :meth:`factor`. Without ``full_spectrum`` the pattern is its own full."""
        if isinstance(self.spectrum, str):
            if pattern_spectrum is None:
                raise SceneError("the scene uses spectrum = \"channels\": a channel "
                                 "characterisation and a pattern are needed to render it")
            S = np.asarray(pattern_spectrum, dtype=np.float64)
            full = S if full_spectrum is None else full_spectrum
        else:
            S, full = self.spectrum, None
        return S * self.factor(full)


def photometric_sum(spectrum) -> float:
    """``K_m sum S ybar dl`` of a (W,) spectrum on the canonical grid."""
    return float(K_M_LM_PER_W * CANONICAL_GRID.step_nm *
                 (np.asarray(spectrum) @ cmfs_on(CANONICAL_GRID)[:, 1]))


def _geometric_quantity(lum, kind: str) -> float:
    f = lum.distribution
    if kind == "luminance_cd_m2":
        return float(f(np.array([[0.0, 0.0, 1.0]]))[0])
    if kind == "intensity_cd":
        return float(f(np.array([[0.0, 0.0, 1.0]]))[0])
    if isinstance(lum, AreaLuminaire):
        return lum.area_m2 * f.cosine_integral_sr()
    return f.integral_sr()


def components_of(scene: Scene) -> list[Component]:
    """Group the scene's luminaires into emission components (see the module docstring):
    one per fixture and kind of level for ``"channels"``, in the order they first appear."""
    groups: dict[str, list] = {}
    for index, lum in enumerate(scene.luminaires):
        emission = lum.emission
        if emission.is_channels:
            spectrum_key = "channels" if emission.fixture is None \
                else f"channels[{emission.fixture}]"
        else:
            spectrum_key = hashlib.sha256(emission.spectrum.tobytes()).hexdigest()[:16]
        photometric = emission.scale is not None
        key = f"{spectrum_key}:{'photometric' if photometric else 'absolute'}"
        if photometric:
            kind, value = emission.scale
            G = _geometric_quantity(lum, kind)
            if not G > 0:
                raise SceneError(f"luminaire {lum.name!r}: its distribution emits nothing "
                                 f"where {kind} is defined; the level cannot be set")
            weight = value / G
        elif emission.is_channels and isinstance(lum, AreaLuminaire):
            weight = 1.0 / lum.area_m2  # the axis intensity spread over the quad
        else:
            weight = 1.0
        groups.setdefault(key, [emission.spectrum, photometric, [], [], emission.fixture])
        groups[key][2].append(index)
        groups[key][3].append(weight)
    return [Component(key, spec, photo, tuple(idx), tuple(w), fixture)
            for key, (spec, photo, idx, w, fixture) in groups.items()]


def quad_samples(corners: np.ndarray, uv: np.ndarray):
    """Points (..., 3) on a planar quad and their area Jacobian (...) from unit-square uv.

    The bilinear map of the four corners; ``mean(f(p) J)`` over uniform uv
    estimates ``integral f dA``.
    """
    c0, c1, c2, c3 = corners
    u, v = uv[..., 0:1], uv[..., 1:2]
    p = (1 - u) * (1 - v) * c0 + u * (1 - v) * c1 + u * v * c2 + (1 - u) * v * c3
    du = (1 - v) * (c1 - c0) + v * (c2 - c3)
    dv = (1 - u) * (c3 - c0) + u * (c2 - c1)
    return p, np.linalg.norm(np.cross(du, dv), axis=-1)


def polygon_irradiance(vertices: np.ndarray, points: np.ndarray, normals: np.ndarray):
    """Unoccluded irradiance per unit radiance of a Lambertian polygon, by Lambert's formula.

    ``E / L = 1/2 sum_i theta_i (n . g_i)``: ``theta_i`` the angle the edge
    ``v_i v_{i+1}`` subtends at the point, ``g_i`` the unit normal of the plane
    through the point and that edge (the contour integral of the configuration
    factor; Baum, Rushmeier and Winget 1989, eq. 1). Exact where the whole
    polygon lies above the point's tangent plane.

    Parameters
    ----------
    vertices : (V, 3) the polygon, in order.
    points, normals : (n, 3) receivers and their unit normals.

    Returns
    -------
    (E (n,), valid (n,) bool, dark (n,) bool): ``valid`` where every vertex is above
    the tangent plane (elsewhere ``E`` is meaningless and the caller samples instead),
    ``dark`` where none is (no light reaches the point).

    References
    ----------
    Baum, D. R., Rushmeier, H. E., Winget, J. M. (1989). Improving radiosity
    solutions through the use of analytically determined form-factors.
    SIGGRAPH '89, 325-334.

    Examples
    --------
    >>> big = np.array([[-1e4, -1e4, 1.0], [1e4, -1e4, 1.0], [1e4, 1e4, 1.0], [-1e4, 1e4, 1.0]])
    >>> E, ok, _ = polygon_irradiance(big, np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))
    >>> bool(ok[0]), round(float(E[0] / np.pi), 6)
    (True, 1.0)
    """
    # component arrays (n, V): no (n, V, 3) temporaries, no np.cross
    # differences in float64, the rest in float32 (relative error ~1e-6, half the time)
    rx, ry, rz = ((vertices[None, :, k] - points[:, k, None]).astype(np.float32)
                  for k in range(3))
    nx, ny, nz = (normals[:, k, None].astype(np.float32) for k in range(3))
    height = rx * nx + ry * ny + rz * nz
    inverse = 1.0 / np.sqrt(rx * rx + ry * ry + rz * rz)
    rx, ry, rz = rx * inverse, ry * inverse, rz * inverse
    sx, sy, sz = (np.roll(c, -1, axis=1) for c in (rx, ry, rz))
    cx, cy, cz = ry * sz - rz * sy, rz * sx - rx * sz, rx * sy - ry * sx
    sine = np.sqrt(cx * cx + cy * cy + cz * cz)
    theta = np.arctan2(sine, rx * sx + ry * sy + rz * sz)
    g = (cx * nx + cy * ny + cz * nz) / np.where(sine > 0, sine, 1.0)
    E = 0.5 * np.abs((theta * g).sum(axis=1, dtype=np.float64))
    return E, (height > 0).all(axis=1), (height <= 0).all(axis=1)


def direct_irradiance(geometry: Geometry, scene: Scene, component: Component, points, normals,
                      samples: int, rng: np.random.Generator, analytic: bool = True,
                      uv: np.ndarray | None = None, light_samples: dict | None = None
                      ) -> np.ndarray:
    """(n,) irradiance per unit spectrum at ``points`` (n, 3) facing unit ``normals`` (n, 3).

    Area luminaires: ``samples`` stratified points on the quad per point (or
    the unit-square points ``uv`` (n, samples, 2) given, or the points and
    area Jacobians ``light_samples[luminaire index] = (y (n, s, 3), J (n, s))``
    of :func:`quad_samples`), each with a shadow ray; point luminaires: one
    shadow ray. Only rays that can carry light
    (both cosines positive) are traced.

    With ``analytic`` (the default), a Lambertian quad wholly above a point's
    tangent plane gives its unoccluded irradiance exactly
    (:func:`polygon_irradiance`) and the shadow rays only its visible share:
    ``E = E_unoccluded * sum_i V_i w_i / sum_i w_i`` over the samples'
    unoccluded integrands ``w_i`` (the ratio estimator of Heitz, Hill and
    McGuire 2018). A point that sees the whole luminaire is then exact, with no
    noise; one in a penumbra keeps the noise of its visibility only. Elsewhere
    (and with ``analytic=False``, as the path tracer's unbiased next-event
    estimation asks) it is the plain Monte Carlo mean.

    References
    ----------
    Heitz, E., Hill, S., McGuire, M. (2018). Combining analytic direct
    illumination and stochastic shadows. I3D '18.
    """
    points = np.asarray(points, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    n = points.shape[0]
    total = np.zeros(n)
    eps = geometry.eps
    for index, weight in zip(component.luminaires, component.weights, strict=True):
        lum = scene.luminaires[index]
        frame = lum.frame()
        if isinstance(lum, PointLuminaire):
            d = lum.position - points
            r2 = np.einsum("ij,ij->i", d, d)
            r = np.sqrt(r2)
            safe_r = np.where(r > 0, r, 1.0)
            w_dir = d / safe_r[:, None]
            cos_x = np.einsum("ij,ij->i", w_dir, normals)
            live = (cos_x > 0) & (r > 4 * eps)
            g = np.zeros(n)
            if live.any():
                local = -w_dir[live] @ frame.T
                origins = points[live] + eps * normals[live]
                to_light = lum.position - origins
                dist = np.linalg.norm(to_light, axis=1)
                blocked = geometry.tracer.occluded(origins, to_light / dist[:, None],
                                                   dist - 2 * eps)
                g[live] = np.where(blocked, 0.0,
                                   weight * lum.distribution(local) * cos_x[live] / r2[live])
            total += g
            continue
        if light_samples is not None and index in light_samples:
            y, J = light_samples[index]
        else:
            y, J = quad_samples(lum.corners, stratified(n, samples, rng) if uv is None else uv)
        estimate = np.zeros(n)
        rest = np.arange(n)
        if (analytic and isinstance(lum.distribution, Isotropic)
                and geometry.tracer.kernel is not None):
            # the same estimator, each point's work in the tracing loop (sim.render.kernel)
            estimate, state = geometry.tracer.direct_quad(points, normals, eps, lum.corners,
                                                          lum.normal, y, J)
            rest = np.flatnonzero(state == 1)
        elif analytic and isinstance(lum.distribution, Isotropic):
            exact, above, below = polygon_irradiance(lum.corners, points, normals)
            front = (points - lum.corners[0]) @ lum.normal > 0
            seen = above & front
            fast = np.flatnonzero(seen)
            estimate[fast] = _visible_share(geometry, points[fast], normals[fast], y[fast],
                                            J[fast], exact[fast], lum.normal)
            rest = np.flatnonzero(~seen & front & ~below)  # the quad across the horizon
        if rest.size:
            estimate[rest] = _sampled_area(geometry, lum, points[rest], normals[rest], y[rest],
                                           J[rest])
        total += weight * estimate
    return total


def _visible_share(geometry, points, normals, y, J, exact, light_normal) -> np.ndarray:
    """``exact`` times the visible share of the samples' unoccluded integrand (see
    :func:`direct_irradiance`); the integrand is formed only where the shadow rays
    disagree (a penumbra): a point whose rays all pass is ``exact``, all blocked 0."""
    m, S = y.shape[:2]
    if m == 0:
        return np.zeros(0)
    eps = geometry.eps
    origins = (points + eps * normals).astype(np.float32)
    blocked = geometry.tracer.shadow(origins, y, 3 * eps)
    hidden = blocked.sum(axis=1)
    out = np.where(hidden == S, 0.0, exact)
    mixed = np.flatnonzero((hidden > 0) & (hidden < S))
    if mixed.size:
        dm = y[mixed] - points[mixed][:, None, :]
        r2 = np.einsum("nsk,nsk->ns", dm, dm)
        w = (np.clip(np.einsum("nsk,nk->ns", dm, normals[mixed]), 0.0, None)
             * np.clip(-(dm @ light_normal), 0.0, None) * J[mixed] / (r2 * r2))
        total = w.sum(axis=1)
        visible = np.where(blocked[mixed], 0.0, w).sum(axis=1)
        out[mixed] = exact[mixed] * visible / np.where(total > 0, total, 1.0)
    return out


def _sampled_area(geometry, lum, points, normals, y, J) -> np.ndarray:
    """The plain Monte Carlo mean over the light samples ``y`` (n, s, 3), ``J`` (n, s)."""
    n, samples = y.shape[:2]
    eps = geometry.eps
    frame = lum.frame()
    d = y - points[:, None, :]
    r2 = np.einsum("nsk,nsk->ns", d, d)
    r = np.sqrt(r2)
    safe_r = np.where(r > 0, r, 1.0)
    w_dir = d / safe_r[..., None]
    cos_x = np.einsum("nsk,nk->ns", w_dir, normals)
    cos_l = -w_dir @ lum.normal
    live = (cos_x > 0) & (cos_l > 0) & (r > 4 * eps)
    contribution = np.zeros((n, samples))
    if live.any():
        rows, cols = np.nonzero(live)
        origins = points[rows] + eps * normals[rows]
        to_light = y[rows, cols] - origins
        dist = np.linalg.norm(to_light, axis=1)
        blocked = geometry.tracer.occluded(origins, to_light / dist[:, None], dist - 3 * eps)
        local = -w_dir[rows, cols] @ frame.T
        value = (lum.distribution(local) * cos_x[rows, cols] * cos_l[rows, cols]
                 * J[rows, cols] / r2[rows, cols])
        contribution[rows, cols] = np.where(blocked, 0.0, value)
    return contribution.mean(axis=1)


def emitted_radiance(scene: Scene, component: Component, emitter, directions) -> np.ndarray:
    """(n,) radiance per unit spectrum seen along rays ``directions`` (n, 3) that hit the
    front of area luminaire ``emitter`` (n,) (-1: none)."""
    out = np.zeros(len(emitter))
    for index, weight in zip(component.luminaires, component.weights, strict=True):
        lum = scene.luminaires[index]
        if not isinstance(lum, AreaLuminaire):
            continue
        hit = emitter == index
        if hit.any():
            local = -np.asarray(directions)[hit] @ lum.frame().T
            out[hit] = weight * lum.distribution(local)
    return out
