"""The isotropic GGX (Trowbridge-Reitz) microfacet distribution, as Mitsuba 3 uses it.

Directions are (n, 3) unit vectors in the local frame (z = the macro normal);
``alpha`` > 0 is the GGX roughness (Mitsuba's ``alpha``, not its square root).

- :func:`ggx_D`: the normal distribution ``D(m)``, normalised so that
  ``integral D(m) cos(theta_m) dm = 1``;
- :func:`smith_G1`: Smith's masking for GGX; the BSDFs use the separable
  ``G = G1(wo) G1(wi)``, as Mitsuba 3's ``MicrofacetDistribution.G``;
- :func:`sample_visible_normal`: a microfacet normal drawn from the distribution
  of normals visible from ``wo``, ``D_wo(m) = G1(wo) max(0, wo.m) D(m) / cos(theta_o)``
  (E. Heitz, "Sampling the GGX Distribution of Visible Normals", JCGT 7(4), 2018);
- :func:`square_quadrature`: Gauss-Legendre nodes on the unit square, for
  deterministic integrals over a sampler's square (albedos).

References: B. Walter, S. Marschner, H. Li, K. Torrance, "Microfacet Models for
Refraction through Rough Surfaces", EGSR 2007 (GGX, its G1); E. Heitz,
"Understanding the Masking-Shadowing Function in Microfacet-Based BRDFs", JCGT
3(2), 2014.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


def ggx_D(m: np.ndarray, alpha: float) -> np.ndarray:
    """(n,) GGX density of microfacet normals ``m`` (n, 3); 0 below the horizon.

    >>> round(float(ggx_D(np.array([[0.0, 0.0, 1.0]]), 0.5)[0]), 6)  # 1 / (pi alpha^2)
    1.27324
    """
    a2 = alpha * alpha
    cos2 = m[:, 2] * m[:, 2]
    s = (m[:, 0] * m[:, 0] + m[:, 1] * m[:, 1]) / a2 + cos2
    return np.where(m[:, 2] > 0, 1.0 / (np.pi * a2 * s * s), 0.0)


def smith_G1(v: np.ndarray, m: np.ndarray, alpha: float) -> np.ndarray:
    """(n,) Smith masking of direction ``v`` for facets ``m`` (both (n, 3)): ``2 / (1 +
    sqrt(1 + alpha^2 tan^2 theta_v))`` where ``v`` sees the facet's front from above the
    macro surface, else 0.

    >>> round(float(smith_G1(np.array([[0.6, 0.0, 0.8]]), np.array([[0.0, 0.0, 1.0]]), 1.0)[0]), 6)
    0.888889
    """
    cos2 = v[:, 2] * v[:, 2]
    sin2 = np.maximum(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1], 0.0)
    tan2 = sin2 / np.where(cos2 > 0, cos2, 1.0)
    g1 = 2.0 / (1.0 + np.sqrt(1.0 + alpha * alpha * tan2))
    seen = (np.einsum("ij,ij->i", v, m) * v[:, 2] > 0) & (cos2 > 0)
    return np.where(seen, g1, 0.0)


def sample_visible_normal(wo: np.ndarray, u: np.ndarray, alpha: float) -> np.ndarray:
    """(n, 3) microfacet normals drawn from ``D_wo`` for ``wo`` (n, 3) with ``wo.z > 0``,
    from ``u`` (n, 2) in [0, 1): the stretch-to-unit-roughness method of Heitz (2018).

    >>> m = sample_visible_normal(np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, 0.0]]), 0.3)
    >>> [round(float(c), 9) for c in m[0]]
    [0.0, 0.0, 1.0]
    """
    # stretch the view direction to the unit-roughness configuration
    vh = np.stack([alpha * wo[:, 0], alpha * wo[:, 1], wo[:, 2]], axis=1)
    vh /= np.linalg.norm(vh, axis=1, keepdims=True)
    # an orthonormal basis around it (any tangent at normal incidence)
    lensq = vh[:, 0] ** 2 + vh[:, 1] ** 2
    has_tangent = lensq > 0
    inv_len = 1.0 / np.sqrt(np.where(has_tangent, lensq, 1.0))
    t1 = np.where(has_tangent[:, None],
                  np.stack([-vh[:, 1] * inv_len, vh[:, 0] * inv_len, np.zeros_like(lensq)], 1),
                  np.array([1.0, 0.0, 0.0]))
    t2 = np.cross(vh, t1)
    # a point on the projected hemisphere: a disk whose far half is squashed by vh.z
    r = np.sqrt(u[:, 0])
    phi = 2.0 * np.pi * u[:, 1]
    p1 = r * np.cos(phi)
    p2 = r * np.sin(phi)
    s = 0.5 * (1.0 + vh[:, 2])
    p2 = (1.0 - s) * np.sqrt(np.maximum(1.0 - p1 * p1, 0.0)) + s * p2
    p3 = np.sqrt(np.maximum(1.0 - p1 * p1 - p2 * p2, 0.0))
    nh = p1[:, None] * t1 + p2[:, None] * t2 + p3[:, None] * vh
    # unstretch back to roughness alpha
    m = np.stack([alpha * nh[:, 0], alpha * nh[:, 1], np.maximum(nh[:, 2], 0.0)], axis=1)
    return m / np.linalg.norm(m, axis=1, keepdims=True)


def reflect(w: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(n, 3) the mirror image of ``w`` about the normals ``m``: ``2 (w.m) m - w``."""
    return 2.0 * np.einsum("ij,ij->i", w, m)[:, None] * m - w


@lru_cache(maxsize=8)
def square_quadrature(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes on [0, 1)^2: ``u`` (nodes^2, 2) and weights (nodes^2,)
    summing to 1 (read-only)."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    x = 0.5 * (x + 1.0)
    w = 0.5 * w
    u = np.stack(np.meshgrid(x, x, indexing="ij"), axis=-1).reshape(-1, 2)
    weights = np.outer(w, w).ravel()
    u.setflags(write=False)
    weights.setflags(write=False)
    return u, weights


def direction_of_cos(cos_theta: np.ndarray) -> np.ndarray:
    """(n, 3) unit directions in the xz half-plane with the given ``cos_theta`` (n,)."""
    cos_theta = np.asarray(cos_theta, dtype=np.float64)
    sin_theta = np.sqrt(np.maximum(1.0 - cos_theta * cos_theta, 0.0))
    return np.stack([sin_theta, np.zeros_like(cos_theta), cos_theta], axis=1)
