"""The reflection models of materials (BSDFs), as Mitsuba 3 defines them.

:func:`bsdf_of` gives a material's :class:`BSDF`. Everything is numpy,
vectorised over n directions, in the LOCAL frame: z is the surface normal on the
side ``wo`` (towards the viewer, or the point that receives the light) is on,
so ``wo[:, 2] > 0``; ``wi`` (towards where the light comes from) with
``wi[:, 2] < 0`` is transmission. Spectra are S samples: the canonical 1 nm grid
(S = 401), or B band means when ``bsdf_of`` is given a (B, 401) matrix of
averaging weights (the Fresnel factor of a metal is computed at 1 nm and then
averaged, so a band holds the mean of the factor, not the factor of mean eta, k).

A material's reflection is split in two parts, so radiosity keeps the diffuse
one and rays carry the other:

- the diffuse part ``rho(l) / pi * |cos_i| * diffuse_weight(wo, wi)``, with
  ``rho`` the material's ``reflectance``: ``diffuse_weight`` is 1 for
  ``diffuse``, 0 for ``conductor``, ``mirror`` and ``glass``, and for
  ``plastic`` the angular factor of Mitsuba's ``roughplastic`` with
  ``nonlinear = false``: ``t(cos_o) t(cos_i) / (eta^2 (1 - R_int))`` (``t`` the
  rough coating's single-scattering directional transmittance, ``R_int`` its
  internal diffuse reflectance, both tabulated as Mitsuba tabulates them: 64
  cosines joined linearly, ``R_int = 2 mean(R(mu; 1/eta) mu)`` over them);
- the glossy or specular part (``eval``, ``pdf``, ``sample``, ``albedo``), with
  no diffuse base in it.

Models (Mitsuba 3's plugins; GGX with the separable Smith ``G``, sampled by
visible normals):

- ``plastic``: ``roughplastic`` (distribution ggx, nonlinear false, int_ior =
  ior, ext_ior 1, specular_reflectance 1); at roughness 0 the smooth limit: a
  Dirac coating reflection ``F(cos_o)`` over the base with ``t = 1 - F``;
- ``conductor``: ``roughconductor`` (ggx, alpha = roughness) with the exact
  complex Fresnel factor of eta + ik; ``conductor`` at roughness 0;
- ``mirror``: ``conductor`` with material "none" (F = 1) and
  specular_reflectance = the material's reflectance;
- ``glass``: ``dielectric`` (int_ior = ior, ext_ior 1): reflection ``F`` and
  refraction ``1 - F``, whose radiance weight carries ``(n_i / n_t)^2`` as
  Mitsuba's in radiance mode; ``thindielectric`` when thin: reflection ``R`` of
  both faces with all internal reflections, transmission ``1 - R`` undeviated.
  A solid pane's ``wo`` may be inside the glass: pass ``inside`` (n,) bool.

Dirac lobes (mirror, smooth conductor and plastic coating, glass) have
``eval = pdf = 0``; ``sample`` returns them with ``delta`` set, the ``weight``
the lobe's reflectance or transmittance over its choice probability and
``pdf`` that probability; :meth:`BSDF.delta_lobes` lists every Dirac lobe with
its full weight, for a transport that follows both of glass's.

References: Mitsuba 3 documentation, "Plugin reference: BSDFs" (roughplastic,
roughconductor, conductor, dielectric, thindielectric); B. Walter et al.,
EGSR 2007; E. Heitz, JCGT 7(4), 2018 (:mod:`sim.render.microfacet`).
"""

from __future__ import annotations

from functools import cached_property, lru_cache

import numpy as np

from sim.colour.grid import CANONICAL_GRID
from sim.errors import RenderError
from sim.render.fresnel import fresnel_conductor, fresnel_dielectric, thin_pane_reflectance
from sim.render.microfacet import (
    direction_of_cos,
    ggx_D,
    reflect,
    sample_visible_normal,
    smith_G1,
    square_quadrature,
)

TRANSMITTANCE_TABLE_SIZE = 64
"""Cosines of roughplastic's coating tables (Mitsuba's ``MI_ROUGH_TRANSMITTANCE_RES``)."""

FRESNEL_TABLE_SIZE = 4097
"""Cosines at which a conductor tabulates its exact Fresnel factor."""

ALBEDO_NODES = 32
"""Gauss-Legendre nodes per axis of the sample square for a rough lobe's albedo."""


def bsdf_of(material, spectral: np.ndarray | None = None) -> BSDF:
    """The BSDF of ``material`` (a :class:`sim.render.scene.Material`), its spectra on the
    canonical grid (``spectral`` None) or band means (``spectral`` a (B, 401) matrix whose
    rows are averaging weights summing to 1)."""
    if spectral is not None:
        spectral = np.asarray(spectral, dtype=np.float64)
        if spectral.ndim != 2 or spectral.shape[1] != CANONICAL_GRID.size:
            raise RenderError(f"spectral weights of shape {spectral.shape}: expected "
                              f"(B, {CANONICAL_GRID.size})")
        if not np.allclose(spectral.sum(axis=1), 1.0, atol=1e-9):
            raise RenderError("spectral weights: each band's row must sum to 1")
    try:
        kind = BSDF_MODELS[material.model]
    except KeyError:
        raise RenderError(f"material {material.name!r}: model {material.model!r}; allowed "
                          f"are {', '.join(BSDF_MODELS)}") from None
    return kind(material, spectral)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("ij,ij->i", a, b)


def _mirror(wo: np.ndarray) -> np.ndarray:
    return wo * np.array([-1.0, -1.0, 1.0])


def _half_vector(wo: np.ndarray, wi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reflection half vector of each pair and whether the pair is a reflection."""
    valid = (wo[:, 2] > 0) & (wi[:, 2] > 0)
    h = wo + wi
    length = np.linalg.norm(h, axis=1, keepdims=True)
    h = np.where(valid[:, None] & (length > 0), h / np.where(length > 0, length, 1.0),
                 np.array([0.0, 0.0, 1.0]))
    return h, valid


class BSDF:
    """The common interface; see the module's docstring for the conventions."""

    model = ""
    delta = False
    has_glossy = True

    def __init__(self, material, spectral: np.ndarray | None = None):
        self.material = material
        self.spectral = spectral

    @property
    def samples(self) -> int:
        """S, the spectral samples of every spectral result."""
        return CANONICAL_GRID.size if self.spectral is None else self.spectral.shape[0]

    def _to_samples(self, values: np.ndarray) -> np.ndarray:
        """(..., 401) values at 1 nm to (..., S)."""
        return values if self.spectral is None else values @ self.spectral.T

    def _flat(self, value: np.ndarray) -> np.ndarray:
        """(n,) a spectrally flat factor as (n, S)."""
        return np.repeat(np.asarray(value, dtype=np.float64)[:, None], self.samples, axis=1)

    def diffuse_weight(self, wo: np.ndarray, wi: np.ndarray) -> np.ndarray:
        """(n,) the diffuse part's angular factor (see the module's docstring)."""
        return np.zeros(len(wo))

    def diffuse_albedo_scale(self) -> float:
        """The cosine-weighted hemispherical mean of ``diffuse_weight``, over ``wi`` and over
        ``wo`` (the diffusely lit case a radiosity patch stands for): the factor on ``rho``
        of the patch's diffuse albedo."""
        return 0.0

    def eval(self, wo: np.ndarray, wi: np.ndarray) -> np.ndarray:
        """(n, S) the glossy part's ``f * |cos_i|``; 0 for Dirac lobes."""
        return np.zeros((len(wo), self.samples))

    def pdf(self, wo: np.ndarray, wi: np.ndarray) -> np.ndarray:
        """(n,) the solid-angle density of :meth:`sample`'s non-Dirac directions."""
        return np.zeros(len(wo))

    def sample(self, wo: np.ndarray, u: np.ndarray, inside: np.ndarray | None = None):
        """``wi`` (n, 3), ``weight`` (n, S) = f |cos_i| / pdf, ``pdf`` (n,), ``delta`` (n,)
        bool, from ``u`` (n, 3) in [0, 1): ``u[:, 0]`` picks a lobe, ``u[:, 1:]`` a
        direction in it. A failed sample (below the horizon) has weight 0."""
        return _mirror(wo), np.zeros((len(wo), self.samples)), np.zeros(len(wo)), \
            np.zeros(len(wo), dtype=bool)

    def delta_lobes(self, wo: np.ndarray, inside: np.ndarray | None = None) -> list:
        """Every Dirac lobe as ``(wi (n, 3), weight (n, S))``, the weight its whole
        reflectance or transmittance (radiance weight); [] for a BSDF with none."""
        return []

    def albedo(self, wo: np.ndarray, samples: int = ALBEDO_NODES,
               inside: np.ndarray | None = None) -> np.ndarray:
        """(n, S) the glossy part's directional albedo at ``wo``: the sum of the Dirac lobes'
        weights (glass: ``R + T``, the energy, without the radiance factor), or for a rough
        lobe the mean of :meth:`sample`'s weight by Gauss-Legendre quadrature with
        ``samples`` nodes per axis of the sample square."""
        return np.zeros((len(wo), self.samples))


class _GGXLobe:
    """A GGX reflection lobe ``F(wo.h) D(h) G1(wo) G1(wi) / (4 cos_o)``, its ``F`` given by
    the owner as (n,) cosines -> (n, S)."""

    def __init__(self, alpha: float, fresnel):
        self.alpha = alpha
        self.fresnel = fresnel

    def eval(self, wo, wi):
        h, valid = _half_vector(wo, wi)
        a = self.alpha
        cos_o = np.where(valid, wo[:, 2], 1.0)
        scalar = ggx_D(h, a) * smith_G1(wo, h, a) * smith_G1(wi, h, a) / (4.0 * cos_o)
        scalar = np.where(valid, scalar, 0.0)
        return scalar[:, None] * self.fresnel(np.clip(_dot(wo, h), 0.0, 1.0))

    def pdf(self, wo, wi):
        h, valid = _half_vector(wo, wi)
        cos_o = np.where(valid, wo[:, 2], 1.0)
        return np.where(valid, ggx_D(h, self.alpha) * smith_G1(wo, h, self.alpha)
                        / (4.0 * cos_o), 0.0)

    def sample(self, wo, u2):
        m = sample_visible_normal(wo, u2, self.alpha)
        wi = reflect(wo, m)
        ok = (wi[:, 2] > 0) & (wo[:, 2] > 0)
        weight = np.where(ok, smith_G1(wi, m, self.alpha), 0.0)[:, None] \
            * self.fresnel(np.clip(_dot(wo, m), 0.0, 1.0))
        return wi, weight, np.where(ok, self.pdf(wo, wi), 0.0)

    def albedo(self, wo, nodes):
        u, w = square_quadrature(nodes)
        n, q = len(wo), len(w)
        wo_q = np.repeat(wo, q, axis=0)
        _, weight, _ = self.sample(wo_q, np.tile(u, (n, 1)))
        return np.einsum("nqs,q->ns", weight.reshape(n, q, -1), w)


class DiffuseBSDF(BSDF):
    """Lambertian: all of it is the diffuse part."""

    model = "diffuse"
    has_glossy = False

    def diffuse_weight(self, wo, wi):
        return np.where((wo[:, 2] > 0) & (wi[:, 2] > 0), 1.0, 0.0)

    def diffuse_albedo_scale(self):
        return 1.0


def rough_dielectric_reflectance(cos_theta: np.ndarray, alpha: float, eta: float) -> np.ndarray:
    """(m,) directional reflectance of a GGX dielectric interface of relative index ``eta``
    at ``cos_theta`` (m,) (single scattering: what Mitsuba's ``eval_reflectance`` integrates);
    the smooth Fresnel reflectance at ``alpha`` 0."""
    cos_theta = np.asarray(cos_theta, dtype=np.float64)
    if alpha == 0.0:
        return fresnel_dielectric(cos_theta, eta)[0]
    lobe = _GGXLobe(alpha, lambda c: fresnel_dielectric(c, eta)[0][:, None])
    # the facets' Fresnel factor has a kink at the critical angle when eta < 1: more nodes
    return lobe.albedo(direction_of_cos(cos_theta), 32 if eta > 1 else 128)[:, 0]


def rough_dielectric_transmittance(cos_theta: np.ndarray, alpha: float,
                                   eta: float) -> np.ndarray:
    """(m,) directional transmittance of a GGX dielectric interface of relative index ``eta``
    at ``cos_theta`` (m,): the mean over visible normals ``m`` of ``(1 - F(wo.m)) G1(wt)``,
    ``wt`` the direction refracted through the facet (single scattering: what Mitsuba's
    ``eval_transmittance`` integrates, by Gauss-Legendre quadrature as here); ``1 - F`` at
    ``alpha`` 0."""
    cos_theta = np.asarray(cos_theta, dtype=np.float64)
    if alpha == 0.0:
        return 1.0 - fresnel_dielectric(cos_theta, eta)[0]
    u, w = square_quadrature(32 if eta > 1 else 128)
    n, q = cos_theta.size, len(w)
    wo = np.repeat(direction_of_cos(cos_theta), q, axis=0)
    m = sample_visible_normal(wo, np.tile(u, (n, 1)), alpha)
    cos_om = np.clip(_dot(wo, m), 0.0, 1.0)
    f, cos_t = fresnel_dielectric(cos_om, eta)
    wt = -wo / eta + (cos_om / eta - cos_t)[:, None] * m
    through = (wt[:, 2] < 0) & (f < 1.0)
    value = np.where(through, (1.0 - f) * smith_G1(wt, m, alpha), 0.0)
    return (value.reshape(n, q) * w).sum(axis=1)


@lru_cache(maxsize=32)
def coating_tables(alpha: float, eta: float) -> tuple[np.ndarray, float]:
    """roughplastic's coating: the external transmittance ``t`` at 64 cosines (1e-6, 1/63,
    ..., 1) and the internal diffuse reflectance ``R_int = 2 mean(R(mu; 1/eta) mu)`` over
    them, as Mitsuba 3 tabulates them. Smooth (``alpha`` 0), ``R_int`` is the exact
    ``2 int F(mu; 1/eta) mu dmu`` instead (Mitsuba's smooth ``plastic`` uses a polynomial fit
    of it): then ``(2 int t mu dmu) / (eta^2 (1 - R_int)) = 1`` and a white smooth plastic
    conserves energy."""
    mu = np.maximum(np.linspace(0.0, 1.0, TRANSMITTANCE_TABLE_SIZE), 1e-6)
    t = rough_dielectric_transmittance(mu, alpha, eta)
    t.setflags(write=False)
    if alpha == 0.0:
        # total internal reflection below the critical cosine, Gauss-Legendre above it
        mu_c = np.sqrt(max(1.0 - 1.0 / (eta * eta), 0.0))
        x, w = np.polynomial.legendre.leggauss(64)
        x = mu_c + 0.5 * (x + 1.0) * (1.0 - mu_c)
        w = 0.5 * w * (1.0 - mu_c)
        r_int = mu_c * mu_c + 2.0 * float(np.sum(fresnel_dielectric(x, 1.0 / eta)[0] * x * w))
    else:
        r_int = 2.0 * float(np.mean(rough_dielectric_reflectance(mu, alpha, 1.0 / eta) * mu))
    return t, r_int


class _OneLobeBSDF(BSDF):
    """A BSDF whose glossy part is one reflection lobe: a GGX lobe (``_lobe``) when rough,
    one Dirac reflection (:meth:`delta_lobes`) when smooth (plastic's coating, a conductor)."""

    def eval(self, wo, wi):
        return super().eval(wo, wi) if self.delta else self._lobe.eval(wo, wi)

    def pdf(self, wo, wi):
        return super().pdf(wo, wi) if self.delta else self._lobe.pdf(wo, wi)

    def sample(self, wo, u, inside=None):
        if self.delta:
            (wi, weight), = self.delta_lobes(wo)
            return wi, weight, np.ones(len(wo)), np.ones(len(wo), dtype=bool)
        wi, weight, pdf = self._lobe.sample(wo, u[:, 1:3])
        return wi, weight, pdf, np.zeros(len(wo), dtype=bool)

    def albedo(self, wo, samples=ALBEDO_NODES, inside=None):
        if self.delta:
            return self.delta_lobes(wo)[0][1]
        return self._lobe.albedo(wo, samples)


class PlasticBSDF(_OneLobeBSDF):
    """Mitsuba 3's ``roughplastic`` (ggx, nonlinear false, ext_ior 1): a diffuse base under
    a dielectric coating."""

    model = "plastic"

    def __init__(self, material, spectral=None):
        super().__init__(material, spectral)
        self.alpha = float(material.roughness)
        self.eta = float(material.ior)
        self.delta = self.alpha == 0.0
        flat = lambda c: self._flat(fresnel_dielectric(c, self.eta)[0])  # noqa: E731
        self._lobe = None if self.delta else _GGXLobe(self.alpha, flat)

    @property
    def _coating(self) -> tuple[np.ndarray, float]:
        """The external transmittance table t (64,) and the internal reflectance R_int."""
        return coating_tables(self.alpha, self.eta)

    def transmittance(self, cos_theta: np.ndarray) -> np.ndarray:
        """(n,) the coating's external transmittance ``t`` at ``cos_theta`` (n,): exact
        ``1 - F`` when smooth, else the table joined linearly."""
        cos_theta = np.clip(np.asarray(cos_theta, dtype=np.float64), 0.0, 1.0)
        if self.delta:
            return 1.0 - fresnel_dielectric(cos_theta, self.eta)[0]
        table, _ = self._coating
        x = cos_theta * (TRANSMITTANCE_TABLE_SIZE - 1)
        index = np.minimum(x.astype(np.int64), TRANSMITTANCE_TABLE_SIZE - 2)
        w1 = x - index
        return (1.0 - w1) * table[index] + w1 * table[index + 1]

    @property
    def internal_reflectance(self) -> float:
        return self._coating[1]

    def diffuse_weight(self, wo, wi):
        scale = 1.0 / (self.eta * self.eta * (1.0 - self.internal_reflectance))
        both = (wo[:, 2] > 0) & (wi[:, 2] > 0)
        return np.where(both, self.transmittance(wo[:, 2]) * self.transmittance(wi[:, 2])
                        * scale, 0.0)

    def diffuse_albedo_scale(self):
        # 2 int t(mu) mu dmu by the trapezoid rule on a fine grid (t is piecewise linear)
        mu = np.linspace(0.0, 1.0, 4097)
        t_mean = 2.0 * float(np.trapezoid(self.transmittance(mu) * mu, mu))
        return t_mean * t_mean / (self.eta * self.eta * (1.0 - self.internal_reflectance))

    def delta_lobes(self, wo, inside=None):
        if not self.delta:
            return []
        return [(_mirror(wo), self._flat(fresnel_dielectric(wo[:, 2], self.eta)[0]))]


class ConductorBSDF(_OneLobeBSDF):
    """Mitsuba 3's ``roughconductor`` (ggx), or ``conductor`` at roughness 0."""

    model = "conductor"

    def __init__(self, material, spectral=None):
        super().__init__(material, spectral)
        self.alpha = float(material.roughness)
        self.delta = self.alpha == 0.0
        self._lobe = None if self.delta else _GGXLobe(self.alpha, self.fresnel)

    def fresnel_exact(self, cos_theta: np.ndarray) -> np.ndarray:
        """(n, S) the metal's Fresnel reflectance at ``cos_theta`` (n,), computed at 1 nm (at
        each distinct eta, k: a table constant over wavelength needs it once) and averaged
        over each band."""
        pairs, inverse = np.unique(np.stack([self.material.eta, self.material.k], axis=1),
                                   axis=0, return_inverse=True)
        inverse = inverse.ravel()
        spread = np.zeros((len(pairs), CANONICAL_GRID.size))
        spread[inverse, np.arange(CANONICAL_GRID.size)] = 1.0
        if self.spectral is not None:
            spread = spread @ self.spectral.T
        return fresnel_conductor(np.asarray(cos_theta)[:, None], pairs[:, 0], pairs[:, 1]) \
            @ spread

    @cached_property
    def _fresnel_table(self) -> np.ndarray:
        """(FRESNEL_TABLE_SIZE, S) the exact factor at cosines 0, 1/(N-1), ..., 1."""
        return self.fresnel_exact(np.linspace(0.0, 1.0, FRESNEL_TABLE_SIZE))

    def fresnel(self, cos_theta: np.ndarray) -> np.ndarray:
        """(n, S) the metal's Fresnel reflectance at ``cos_theta`` (n,): the exact factor
        tabulated at :data:`FRESNEL_TABLE_SIZE` cosines and joined linearly (within 2e-6 of
        :meth:`fresnel_exact`, tested; a ray then costs S products, not 401 complex
        Fresnel equations)."""
        x = np.clip(np.asarray(cos_theta, dtype=np.float64), 0.0, 1.0) \
            * (FRESNEL_TABLE_SIZE - 1)
        index = np.minimum(x.astype(np.int64), FRESNEL_TABLE_SIZE - 2)
        w1 = (x - index)[:, None]
        table = self._fresnel_table
        return (1.0 - w1) * table[index] + w1 * table[index + 1]

    def delta_lobes(self, wo, inside=None):
        return [(_mirror(wo), self.fresnel(wo[:, 2]))] if self.delta else []


class MirrorBSDF(BSDF):
    """Mitsuba 3's ``conductor`` with material "none": a Dirac reflection of ``reflectance``."""

    model = "mirror"
    delta = True

    def delta_lobes(self, wo, inside=None):
        weight = np.broadcast_to(self._to_samples(self.material.reflectance),
                                 (len(wo), self.samples)).copy()
        return [(_mirror(wo), np.where(wo[:, 2:3] > 0, weight, 0.0))]

    def sample(self, wo, u, inside=None):
        (wi, weight), = self.delta_lobes(wo)
        return wi, weight, np.ones(len(wo)), np.ones(len(wo), dtype=bool)

    def albedo(self, wo, samples=ALBEDO_NODES, inside=None):
        return self.delta_lobes(wo)[0][1]


class GlassBSDF(BSDF):
    """Mitsuba 3's ``dielectric`` (a solid's surface) or ``thindielectric`` (a pane)."""

    model = "glass"
    delta = True

    def __init__(self, material, spectral=None):
        super().__init__(material, spectral)
        self.ior = float(material.ior)
        self.thin = bool(material.thin)

    def _split(self, wo, inside):
        """Reflectance R (n,), transmittance T (n,), the transmitted direction (n, 3) and the
        radiance factor of transmission (n,)."""
        cos_o = np.clip(wo[:, 2], 0.0, 1.0)
        if self.thin:
            r = thin_pane_reflectance(cos_o, self.ior)
            return r, 1.0 - r, -wo, np.ones(len(wo))
        eta = np.full(len(wo), self.ior)
        if inside is not None:
            eta = np.where(np.asarray(inside, dtype=bool), 1.0 / self.ior, eta)
        r, cos_t = fresnel_dielectric(cos_o, eta)
        # refraction: the tangential part shrinks by 1/eta, the normal part is -cos_t
        wt = -wo / eta[:, None]
        wt[:, 2] = -cos_t
        return r, 1.0 - r, wt, 1.0 / (eta * eta)

    def delta_lobes(self, wo, inside=None):
        r, t, wt, factor = self._split(wo, inside)
        return [(_mirror(wo), self._flat(r)), (wt, self._flat(t * factor))]

    def sample(self, wo, u, inside=None):
        r, t, wt, factor = self._split(wo, inside)
        reflected = u[:, 0] < r
        wi = np.where(reflected[:, None], _mirror(wo), wt)
        # chosen with probability R or T, each lobe's weight over its probability is 1
        # (times the radiance factor for the refraction)
        weight = np.where(reflected, 1.0, np.where(t > 0, factor, 0.0))
        return wi, self._flat(weight), np.where(reflected, r, t), np.ones(len(wo), dtype=bool)

    def albedo(self, wo, samples=ALBEDO_NODES, inside=None):
        r, t, _, _ = self._split(wo, inside)
        return self._flat(r + t)


BSDF_MODELS = {"diffuse": DiffuseBSDF, "plastic": PlasticBSDF, "conductor": ConductorBSDF,
               "mirror": MirrorBSDF, "glass": GlassBSDF}
"""Each material model's BSDF class."""
