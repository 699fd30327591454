"""The glossy and specular part of the transport, carried by rays (issue 24).

Radiosity keeps the diffuse part. Light that meets a non-diffuse surface (plastic's
coating, a conductor, a mirror, glass) is carried by rays from the points that need it:

- **camera hits** on a non-diffuse material: its diffuse base (plastic) is shaded as a
  diffuse hit weighted by the BSDF's ``diffuse_weight``; its glossy/specular part by
  BSDF-sampled rays (:func:`walk`) that follow the chain to a diffuse point (shaded as a
  primary hit: shadow rays and the method's gather, times the chain's factor) or to an
  emitter; at each rough vertex next-event estimation with the glossy ``eval`` (area and
  point luminaires), weighted against BSDF sampling by the power heuristic for area
  luminaires (Veach 1997, ch. 9);
- **between surfaces**: each patch casts a second set of cosine rays; those that meet a
  non-diffuse surface continue through it (:func:`walk`), giving *extended form factors*
  ``G_ik(b)`` (patch i sees patch k's exitance through the chain, band factor b) and the
  direct light reaching patch i through the chain (rays that end on a luminaire): both
  enter the radiosity solve, and their sum at a patch is added to the irradiance of the
  camera's diffuse hits on it (patch-constant, like the radiosity itself);
- **sensors**: their gather rays that meet a non-diffuse surface continue the same way.

Light through a chain goes to the fragment of the diffuse material it finally leaves (or
the unit material for an emitter seen), its spectral factor per band in ``c_b`` — or, when
it is flat across the bands (dielectric coatings, glass, a grey mirror), in ``c0`` at 1 nm.
Everything stays linear in each component's spectrum.

References
----------
Veach, E. (1997). Robust Monte Carlo methods for light transport simulation. PhD thesis,
Stanford University, ch. 9 (multiple importance sampling).
Sillion, F., Arvo, J., Westin, S., Greenberg, D. (1991). A global illumination solution
for general reflectance distributions. SIGGRAPH '91 (extended form factors).
"""

from __future__ import annotations

import numpy as np

from sim.render.bsdf import bsdf_of
from sim.render.lights import Component, direct_irradiance, emitted_radiance, quad_samples
from sim.render.sampling import cosine_hemisphere, stratified, tangent_frames
from sim.render.scene import AreaLuminaire, PointLuminaire

BASE_POINTS = 16
"""Points per luminaire (and directions) the diffuse base's weights are averaged over."""

FLAT_TOLERANCE = 1e-6
"""A chain factor whose bands differ by less than this share is spectrally flat: its light
goes to ``c0`` (1 nm exact) instead of the bands."""


def model_of(material) -> str:
    return getattr(material, "model", "diffuse")


def has_glossy(scene) -> bool:
    """Whether any material is not diffuse (else the transport is today's, unchanged)."""
    return any(model_of(m) != "diffuse" for m in scene.materials)


def glossy_key_parts(scene, settings) -> list:
    """What the glossy stage's settings add to the transport key: nothing for a diffuse
    scene (its key is today's); each material's model and parameters are in the key
    already (:func:`sim.render.light_transport.transport_key`)."""
    if not has_glossy(scene):
        return []
    return ["glossy", settings.glossy_rays, settings.glossy_depth, settings.glossy_patch_rays]


FRESNEL_TABLE = 4096
"""Intervals of cos theta in a conductor's tabulated Fresnel factor (:func:`tabulate_fresnel`):
linear interpolation of the smooth factor, off by < 1e-6 for the named metals."""


def tabulate_fresnel(bsdf) -> None:
    """Give a conductor's BSDF a tabulated Fresnel factor: its own computes the complex
    Fresnel equations at every 1 nm wavelength and averages them per band, for each of the
    transport's millions of evaluations (half a minute of a normal solve of a room with a
    metal block). The table is that same factor at ``FRESNEL_TABLE + 1`` cosines. This sets
    the BSDF's ``fresnel`` and its GGX lobe's (sim/render/bsdf.py's structure)."""
    nodes = np.linspace(0.0, 1.0, FRESNEL_TABLE + 1)
    table = bsdf.fresnel(nodes)  # (nodes, S)

    def fresnel(cos_theta):
        x = np.clip(np.asarray(cos_theta, np.float64), 0.0, 1.0) * FRESNEL_TABLE
        i = np.minimum(x.astype(np.int64), FRESNEL_TABLE - 1)
        f = (x - i)[:, None]
        return table[i] * (1.0 - f) + table[i + 1] * f

    bsdf.fresnel = fresnel
    if getattr(bsdf, "_lobe", None) is not None:
        bsdf._lobe.fresnel = fresnel


def band_matrix(bands, keep) -> np.ndarray:
    """(kept, 401) averaging weights of the kept bands (rows sum to 1)."""
    which = bands.band_of_sample
    A = (which[None, :] == np.flatnonzero(keep)[:, None]).astype(np.float64)
    return A / A.sum(axis=1, keepdims=True)


def to_local(vectors, normals):
    t, s = tangent_frames(normals)
    return np.stack([np.einsum("ij,ij->i", vectors, t), np.einsum("ij,ij->i", vectors, s),
                     np.einsum("ij,ij->i", vectors, normals)], axis=1)


def to_world(local, normals):
    t, s = tangent_frames(normals)
    return local[:, :1] * t + local[:, 1:2] * s + local[:, 2:3] * normals


class GlossyContext:
    """The scene's non-diffuse materials in the transport's kept bands, and the helpers the
    pixel stage, the radiosity and the sensors share."""

    def __init__(self, scene, geometry, bands, keep, settings):
        self.scene, self.geometry, self.settings = scene, geometry, settings
        self.nb = int(keep.sum())
        matrix = band_matrix(bands, keep)
        M = len(scene.materials)
        self.glossy = np.zeros(M + 2, bool)  # has a glossy/specular lobe
        self.base = np.ones(M + 2, bool)  # has a diffuse part
        self.base[M] = False  # black
        self.bsdfs: dict = {}
        self.albedo_scale = np.ones(M + 2)
        for i, m in enumerate(scene.materials):
            if model_of(m) == "diffuse":
                continue
            b = bsdf_of(m, spectral=matrix)
            if m.model == "conductor":
                tabulate_fresnel(b)
            self.bsdfs[i] = b
            self.glossy[i] = True
            self.albedo_scale[i] = b.diffuse_albedo_scale() if m.model == "plastic" else 0.0
            self.base[i] = m.model == "plastic"
        self.plastic = np.array([i in self.bsdfs and scene.materials[i].model == "plastic"
                                 for i in range(M)] + [False, False])
        self.area = [i for i, lum in enumerate(scene.luminaires)
                     if isinstance(lum, AreaLuminaire)]

    # -- the diffuse base's weights ----------------------------------------------------
    def base_weights(self, material, wo_local, normals, points):
        """Weights of the diffuse base at points of plastic: per luminaire the BSDF's
        ``diffuse_weight`` averaged over :data:`BASE_POINTS` points of the luminaire, each
        weighted by its unoccluded share of the irradiance (exact where the luminaire is
        wholly seen; the shadow rays then scale the sum), and its cosine-weighted mean over
        16 directions (the interreflected light's). An approximation of the per-ray weight,
        documented in docs/rendering.md."""
        n = material.size
        lum_w = {i: np.ones(n) for i in range(len(self.scene.luminaires))}
        ind_w = np.ones(n)
        grid = stratified(1, BASE_POINTS, np.random.default_rng(7))[0]
        cosine = cosine_hemisphere(grid)
        for m in np.unique(material):
            if not self.plastic[m]:
                continue
            sel = np.flatnonzero(material == m)
            b = self.bsdfs[int(m)]
            wo = wo_local[sel]
            ind_w[sel] = np.mean([b.diffuse_weight(wo, np.broadcast_to(c, wo.shape))
                                  for c in cosine], axis=0)
            x, nrm = points[sel], normals[sel]
            for i, lum in enumerate(self.scene.luminaires):
                targets = quad_samples(lum.corners, grid)[0] \
                    if isinstance(lum, AreaLuminaire) else lum.position[None]
                total, weighted = np.zeros(sel.size), np.zeros(sel.size)
                for y in targets:
                    d = y - x
                    r2 = np.einsum("ij,ij->i", d, d)
                    d /= np.sqrt(r2)[:, None]
                    g = np.clip(np.einsum("ij,ij->i", d, nrm), 0, None) / r2
                    if isinstance(lum, AreaLuminaire):
                        g *= np.clip(-(d @ lum.normal), 0, None)
                    total += g
                    weighted += g * b.diffuse_weight(wo, to_local(d, nrm))
                lum_w[i][sel] = np.where(total > 0, weighted / np.where(total > 0, total, 1),
                                         ind_w[sel])
        return lum_w, ind_w

    def direct(self, comp, points, normals, lum_w, rng):
        """(n,) direct irradiance per unit spectrum with the diffuse base's weights."""
        total = np.zeros(points.shape[0])
        for index, weight in zip(comp.luminaires, comp.weights, strict=True):
            single = Component(comp.key, comp.spectrum, comp.photometric, (index,), (weight,))
            total += lum_w[index] * direct_irradiance(
                self.geometry, self.scene, single, points, normals,
                self.settings.shadow_rays, rng)
        return total

    # -- chains ----------------------------------------------------------------------
    def walk(self, origins, directions, throughput, owner, rng, components, nee=False,
             skip_first=False, exitance=False):
        """Follow rays (n, 3) with band factors ``throughput`` (n, nb) through non-diffuse
        surfaces, up to ``glossy_depth`` vertices.

        Returns ``(diffuse_ends, emitter_light, nee_light)``:
        ``diffuse_ends`` a dict of arrays (owner, point, normal, wo (world, towards the
        previous vertex), material, patch, throughput) for every hit with a diffuse part
        (its glossy lobe, if any, followed on); ``emitter_light[k]`` (n_owner-rows) as
        (owner, radiance (m, nb)) per component of luminaires met (MIS-weighted after a
        rough vertex when ``nee``); ``nee_light[k]`` the same from next-event estimation
        at rough vertices (only with ``nee``)."""
        geometry = self.geometry
        eps = geometry.eps
        K = len(components)
        ends = {key: [] for key in ("owner", "point", "normal", "wo", "material", "patch",
                                    "throughput")}
        emitted = [([], []) for _ in range(K)]
        nee_out = [([], []) for _ in range(K)]
        o = np.asarray(origins, np.float64)
        d = np.asarray(directions, np.float64)
        t = np.asarray(throughput, np.float64)
        own = np.asarray(owner)
        rough = np.zeros(own.size, bool)
        pdf_prev = np.zeros(own.size)
        ray = np.arange(own.size)  # each ray's first ray (depth-0 ends are told apart)
        ends["ray"], ends["depth"] = [], []
        for depth in range(self.settings.glossy_depth + 1):
            if own.size == 0:
                break
            prim, _, u, v = geometry.tracer.intersect(o, d)
            patch, material, emitter, facing = geometry.resolve(prim, d)
            hit = prim >= 0
            # luminaires met
            lit = np.flatnonzero(emitter >= 0)
            if lit.size and depth > 0:  # depth 0: the light seen or a shadow ray's
                w_mis = np.ones(lit.size)
                if nee:
                    w_mis = self._mis_bsdf(lit, emitter, o, d, prim, u, v, rough, pdf_prev)
                for k, comp in enumerate(components):
                    L = emitted_radiance(self.scene, comp, emitter[lit], d[lit]) * w_mis
                    if np.any(L > 0):
                        emitted[k][0].append(own[lit])
                        emitted[k][1].append(L[:, None] * t[lit])
            # a miss's barycentrics are Embree's leftovers (maybe NaN): zero before use
            points = geometry.hit_points(prim, np.where(hit, u, 0), np.where(hit, v, 0))
            wo = -d
            based = np.flatnonzero(hit & self.base[material])
            t_end = t
            if exitance and based.size:
                based, t_end = self._exitance_ends(based, depth, material, wo, facing, t)
            if based.size and not (skip_first and depth == 0 and not exitance):
                ends["ray"].append(ray[based])
                ends["depth"].append(np.full(based.size, depth))
                for key, value in (("owner", own), ("point", points), ("normal", facing),
                                   ("wo", wo), ("material", material), ("patch", patch),
                                   ("throughput", t_end)):
                    ends[key].append(value[based])
            go = np.flatnonzero(hit & self.glossy[material])
            if go.size == 0 or depth == self.settings.glossy_depth:
                break
            new_o, new_d, new_t, new_own, new_rough, new_pdf, new_ray = ([] for _ in range(7))
            for m in np.unique(material[go]):
                sel = go[material[go] == m]
                b = self.bsdfs[int(m)]
                wo_l = to_local(wo[sel], facing[sel])
                if nee and not b.delta:
                    self._nee(b, sel, points, facing, wo_l, t, own, components, nee_out, rng)
                inside = None
                if b.model == "glass" and not ctx_thin(self.scene.materials[int(m)]):
                    # a closed solid's triangles face out: a back-face hit is from inside
                    inside = np.einsum("ij,ij->i", facing[sel],
                                       geometry.normals[prim[sel]]) < 0
                wi_l, weight, pdf, delta = b.sample(wo_l, rng.random((sel.size, 3)), inside)
                alive = np.flatnonzero(np.any(weight > 0, axis=1))
                if alive.size == 0:
                    continue
                s = sel[alive]
                wi = to_world(wi_l[alive], facing[s])
                side = np.where(wi_l[alive, 2] >= 0, 1.0, -1.0)
                new_o.append(points[s] + eps * side[:, None] * facing[s])
                new_d.append(wi)
                new_t.append(t[s] * weight[alive])
                new_own.append(own[s])
                new_rough.append(~delta[alive])
                new_pdf.append(pdf[alive])
                new_ray.append(ray[s])
            if not new_o:
                break
            o, d, t, own = (np.concatenate(x) for x in (new_o, new_d, new_t, new_own))
            rough, pdf_prev = np.concatenate(new_rough), np.concatenate(new_pdf)
            ray = np.concatenate(new_ray)
        ends = {key: (np.concatenate(v) if v else None) for key, v in ends.items()}
        join = [(np.concatenate(a) if a else np.zeros(0, int),
                 np.concatenate(b) if b else np.zeros((0, self.nb))) for a, b in emitted]
        nees = [(np.concatenate(a) if a else np.zeros(0, int),
                 np.concatenate(b) if b else np.zeros((0, self.nb))) for a, b in nee_out]
        return ends, join, nees

    def exit_ratio(self, material, wo_local):
        """(n,) a plastic patch's diffuse radiance towards ``wo`` over its Lambertian mean:
        the cosine-weighted mean of ``diffuse_weight(wo, .)`` over ``albedo_scale`` (1 for
        diffuse). The radiosity's B spreads a patch's exitance evenly; plastic sends more of
        it near the normal (1.05x at normal incidence for ior 1.5), which lights a ceiling
        above a plastic floor 5 % more than B says."""
        ratio = np.ones(material.size)
        grid = cosine_hemisphere(stratified(1, BASE_POINTS, np.random.default_rng(7))[0])
        for m in np.unique(material):
            if not self.plastic[m]:
                continue
            sel = np.flatnonzero(material == m)
            b = self.bsdfs[int(m)]
            mean = np.mean([b.diffuse_weight(wo_local[sel], np.broadcast_to(c, (sel.size, 3)))
                            for c in grid], axis=0)
            ratio[sel] = mean / self.albedo_scale[m]
        return ratio

    def _exitance_ends(self, based, depth, material, wo, facing, t):
        """Ends whose patch's exitance is read (form factors, sensors): their throughput
        times :meth:`exit_ratio`; at depth 0 (the ray's own first hit, counted in the form
        factors at its Lambertian B) only plastic's, with the ratio's excess (ratio - 1)."""
        if depth == 0:
            based = based[self.plastic[material[based]]]
        if based.size == 0:
            return based, t
        ratio = self.exit_ratio(material[based], to_local(wo[based], facing[based]))
        t_end = t.copy()  # the chain goes on with t: only the ends' copy is weighted
        t_end[based] *= (ratio - 1.0 if depth == 0 else ratio)[:, None]
        return based, t_end

    def _light_pdf(self, index, origin, target, cos_l):
        """Solid-angle pdf of uniform area sampling of luminaire ``index``."""
        lum = self.scene.luminaires[index]
        r2 = np.einsum("ij,ij->i", target - origin, target - origin)
        return r2 / (np.clip(cos_l, 1e-12, None) * lum.area_m2)

    def _mis_bsdf(self, lit, emitter, o, d, prim, u, v, rough, pdf_prev):
        """Power-heuristic weights of BSDF-sampled rays that met a luminaire after a rough
        vertex (1 after a Dirac vertex or the camera)."""
        w = np.ones(lit.size)
        r = rough[lit]
        if not r.any():
            return w
        idx = lit[r]
        y = self.geometry.hit_points(prim[idx], u[idx], v[idx])
        for i in np.unique(emitter[idx]):
            sel = np.flatnonzero(emitter[idx] == i)
            lum = self.scene.luminaires[int(i)]
            cos_l = -(d[idx[sel]] @ lum.normal)
            p_l = self._light_pdf(int(i), o[idx[sel]], y[sel], cos_l)
            p_b = pdf_prev[idx[sel]]
            w[np.flatnonzero(r)[sel]] = p_b ** 2 / (p_b ** 2 + p_l ** 2)
        return w

    def _nee(self, b, sel, points, facing, wo_l, t, own, components, out, rng):
        """Next-event estimation at rough vertices ``sel``: one sample per area luminaire
        (MIS-weighted), one shadow ray per point luminaire."""
        geometry, eps = self.geometry, self.geometry.eps
        x = points[sel]
        nrm = facing[sel]
        for k, comp in enumerate(components):
            L_total = np.zeros((sel.size, self.nb))
            for index, weight in zip(comp.luminaires, comp.weights, strict=True):
                lum = self.scene.luminaires[index]
                if isinstance(lum, PointLuminaire):
                    dvec = lum.position - x
                    r2 = np.einsum("ij,ij->i", dvec, dvec)
                    wi = dvec / np.sqrt(r2)[:, None]
                    local = -wi @ lum.frame().T
                    L_in = weight * lum.distribution(local) / r2
                    p_l = None
                    target = lum.position[None].repeat(sel.size, 0)
                else:
                    y, J = quad_samples(lum.corners, rng.random((sel.size, 2)))
                    dvec = y - x
                    r2 = np.einsum("ij,ij->i", dvec, dvec)
                    wi = dvec / np.sqrt(r2)[:, None]
                    cos_l = -(wi @ lum.normal)
                    local = -wi @ lum.frame().T
                    L_in = np.where(cos_l > 0, weight * lum.distribution(local) * cos_l * J
                                    / r2, 0.0)  # radiance x dOmega / pdf_area
                    p_l = r2 / np.clip(cos_l * lum.area_m2, 1e-12, None)
                    target = y
                wi_l = to_local(wi, nrm)
                f = b.eval(wo_l, wi_l)  # (m, nb), cosine included
                live = np.flatnonzero((L_in > 0) & np.any(f > 0, axis=1))
                if live.size == 0:
                    continue
                origin = x[live] + eps * np.where(wi_l[live, 2:3] >= 0, 1.0, -1.0) * nrm[live]
                to = target[live] - origin
                dist = np.linalg.norm(to, axis=1)
                blocked = geometry.tracer.occluded(origin, to / dist[:, None], dist - 3 * eps)
                w = np.ones(live.size)
                if p_l is not None:
                    p_b = b.pdf(wo_l[live], wi_l[live])
                    w = p_l[live] ** 2 / (p_l[live] ** 2 + p_b ** 2)
                contrib = np.where(blocked[:, None], 0.0,
                                   (L_in[live] * w)[:, None] * f[live])
                L_total[live] += contrib
            if np.any(L_total > 0):
                out[k][0].append(own[sel])
                out[k][1].append(L_total * t[sel])


def ctx_thin(material) -> bool:
    return bool(getattr(material, "thin", False))


def is_flat(values: np.ndarray) -> np.ndarray:
    """(n,) whether each row (n, nb) is the same in every band (to FLAT_TOLERANCE)."""
    if values.shape[1] == 0:
        return np.ones(values.shape[0], bool)
    top = values.max(axis=1)
    return (top - values.min(axis=1)) <= FLAT_TOLERANCE * np.where(top > 0, top, 1.0)


def merge_fragments(parts, K: int, width: int):
    """Sum fragment lists ``parts`` [(keys (F_i,), [coefs (F_i, width)] * K)] into one
    (keys unique and sorted, [coefs] * K): every component gets the same keys."""
    parts = [p for p in parts if p[0].size]
    if not parts:
        return np.zeros(0, np.int64), [np.zeros((0, width), np.float32) for _ in range(K)]
    keys = np.concatenate([p[0] for p in parts])
    union, inverse = np.unique(keys, return_inverse=True)
    inverse = inverse.reshape(-1)
    out = []
    for k in range(K):
        c = np.zeros((union.size, width), np.float64)
        np.add.at(c, inverse, np.concatenate([p[1][k] for p in parts]).astype(np.float64))
        out.append(c.astype(np.float32))
    return union, out


class CameraGlossy:
    """The pixel stage's non-diffuse part: see the module docstring."""

    def __init__(self, ctx: GlossyContext, method, components, spp: int):
        self.ctx, self.method, self.components, self.spp = ctx, method, components, spp
        self.extra = getattr(method, "glossy_irradiance", None)  # (P + 1, K nb) or None

    def fragments(self, camera_origin, directions, pixel, prim, material, patch, rng):
        """(keys, [coefs (F, 1 + nb)] * K) of the light the camera sees through non-diffuse
        surfaces (and the patch-constant glossy irradiance of diffuse hits)."""
        ctx, K, nb, spp = self.ctx, len(self.components), self.ctx.nb, self.spp
        geometry = ctx.geometry
        rows = [[] for _ in range(3)]  # keys, c0 (K, m), cb (K, m, nb)
        # diffuse primary hits: the light reaching their patch through glossy chains
        diffuse = np.flatnonzero((prim >= 0) & (material != geometry.black)
                                 & ~ctx.glossy[material])
        if self.extra is not None and diffuse.size:
            cb = self.extra[np.where(patch[diffuse] >= 0, patch[diffuse], -1)]
            rows[0].append(material[diffuse].astype(np.int64) * (1 << 32) + pixel[diffuse])
            rows[1].append(np.zeros((K, diffuse.size)))
            rows[2].append(cb.reshape(diffuse.size, K, nb).transpose(1, 0, 2) / spp)
        chosen = np.flatnonzero((prim >= 0) & ctx.glossy[material])
        if chosen.size:
            R = int(self.ctx.settings.glossy_rays)
            if all(ctx.bsdfs[int(m)].delta and ctx.scene.materials[int(m)].model != "glass"
                   for m in np.unique(material[chosen])):
                R = 1  # a Dirac chain without choice: one ray says it all
            n = chosen.size
            d = np.tile(directions[chosen], (R, 1)).astype(np.float64)
            o = np.broadcast_to(camera_origin, d.shape)
            own = np.tile(pixel[chosen], R)
            t = np.full((n * R, nb), 1.0 / R)
            ends, emitted, nee = ctx.walk(o, d, t, own, rng, self.components, nee=True)
            if ends["owner"] is not None:
                first = ends["depth"] == 0
                keep = ~first | (ends["ray"] < n)  # the base of a primary hit once, not R times
                for key in ends:
                    ends[key] = ends[key][keep]
                ends["throughput"][ends["depth"] == 0] *= R
                self._shade(ends, rows, rng)
            unit = geometry.unit
            for k in range(K):
                for owner, L in (emitted[k], nee[k]):
                    if owner.size == 0:
                        continue
                    flat = is_flat(L)
                    c0 = np.zeros((K, owner.size))
                    cb = np.zeros((K, owner.size, nb))
                    c0[k] = np.where(flat, np.pi * L[:, 0], 0.0) / spp
                    cb[k] = np.where(flat[:, None], 0.0, np.pi * L) / spp
                    rows[0].append(unit * (1 << 32) + owner.astype(np.int64))
                    rows[1].append(c0)
                    rows[2].append(cb)
        if not rows[0]:
            return np.zeros(0, np.int64), [np.zeros((0, 1 + nb), np.float32) for _ in range(K)]
        keys = np.concatenate(rows[0])
        c0 = np.concatenate(rows[1], axis=1)
        cb = np.concatenate(rows[2], axis=1)
        return merge_fragments([(keys, [np.concatenate([c0[k][:, None], cb[k]], axis=1)
                                        for k in range(K)])], K, 1 + nb)

    def _shade(self, ends, rows, rng):
        """Diffuse ends of chains: direct light (shadow rays) and interreflected light (the
        method's gather), as for a primary hit, times the chain's factor."""
        ctx, K, nb, spp = self.ctx, len(self.components), self.ctx.nb, self.spp
        points, normals, material = ends["point"], ends["normal"], ends["material"]
        t = ends["throughput"]
        m = points.shape[0]
        wo_l = to_local(ends["wo"], normals)
        lum_w, ind_w = ctx.base_weights(material, wo_l, normals, points)
        indirect = self.method(points, normals, ctx.settings.gather_rays, rng)
        flat = is_flat(t)
        c0 = np.zeros((K, m))
        cb = np.zeros((K, m, nb))
        for k, comp in enumerate(self.components):
            E = ctx.direct(comp, points, normals, lum_w, rng)
            ind = np.asarray(indirect[k], np.float64)[:, -nb:] if nb else np.zeros((m, 0))
            if self.extra is not None:
                ind = ind + self.extra[np.where(ends["patch"] >= 0, ends["patch"], -1),
                                       k * nb:(k + 1) * nb]
            ind = ind * ind_w[:, None]
            c0[k] = np.where(flat, E * t[:, 0], 0.0) / spp
            cb[k] = (ind * t + np.where(flat, 0.0, E)[:, None] * t) / spp
        rows[0].append(material.astype(np.int64) * (1 << 32) + ends["owner"].astype(np.int64))
        rows[1].append(c0)
        rows[2].append(cb)


class ExtendedFormFactors:
    """Patches' light through non-diffuse surfaces (see the module docstring): ``G`` the
    extended form factors, sparse rows with a factor per band, and ``E_via`` (P, K, nb) the
    direct light through chains, from ``rays`` cosine rays per patch."""

    def __init__(self, ctx: GlossyContext, components, rays: int, rng):
        geometry = ctx.geometry
        P, nb, K = geometry.patch_count, ctx.nb, len(components)
        self.P, self.nb, self.K = P, nb, K
        self.E_via = np.zeros((P, K, nb))
        rows, cols, factors = [], [], []
        seed = int(rng.integers(1 << 62))
        step = max(1, (1 << 16) // rays)
        for a in range(0, P, step):
            b = min(P, a + step)
            crng = np.random.default_rng([seed, a])
            uv = stratified(b - a, rays, crng)
            points, normals, _ = geometry.sample_patches(np.arange(a, b), uv)
            local = cosine_hemisphere(stratified(b - a, rays, crng)).reshape(-1, 3)
            nrm = np.ascontiguousarray(normals).reshape(-1, 3)
            d = to_world(local, nrm)
            o = np.ascontiguousarray(points).reshape(-1, 3) + geometry.eps * nrm
            owner = np.repeat(np.arange(a, b), rays)
            ends, emitted, nee = ctx.walk(o, d, np.ones((o.shape[0], nb)), owner, crng,
                                          components, nee=True, skip_first=True,
                                          exitance=True)
            if ends["owner"] is not None:
                rows.append(ends["owner"])
                cols.append(ends["patch"])
                factors.append(ends["throughput"] / rays)
            for k in range(K):
                for owner_k, L in (emitted[k], nee[k]):
                    if owner_k.size:
                        np.add.at(self.E_via[:, k], owner_k, np.pi * L / rays)
        if rows:
            r, c, f = np.concatenate(rows), np.concatenate(cols), np.concatenate(factors)
            ok = c >= 0
            key = r[ok].astype(np.int64) * (P + 1) + c[ok]
            unique, inverse = np.unique(key, return_inverse=True)
            g = np.zeros((unique.size, nb))
            np.add.at(g, inverse.reshape(-1), f[ok])
            self.rows, self.cols = unique // (P + 1), unique % (P + 1)
            self.g = g.astype(np.float32)
            self.starts = np.flatnonzero(np.r_[True, self.rows[1:] != self.rows[:-1]])
        else:
            self.rows = self.cols = self.starts = np.zeros(0, np.int64)
            self.g = np.zeros((0, nb), np.float32)
        self.entries = int(self.rows.size)

    def apply(self, X: np.ndarray) -> np.ndarray:
        """``G X`` for X (P, K' nb) (any number K' of components side by side)."""
        out = np.zeros(X.shape, X.dtype)
        if self.rows.size == 0:
            return out
        Kx = X.shape[1] // max(self.nb, 1)
        contrib = self.g[:, None, :] * X.reshape(X.shape[0], Kx, self.nb)[self.cols]
        summed = np.add.reduceat(contrib, self.starts, axis=0)
        out[self.rows[self.starts]] = summed.reshape(self.starts.size, -1)
        return out


def through_glossy(ctx: GlossyContext, components, B_ext, points, normals, rays: int, rng):
    """Per component (n, nb) the irradiance at ``points`` reaching them through non-diffuse
    surfaces: cosine rays, the chain's diffuse end's exitance (``B_ext`` (P + 1, K nb), its
    last row zeros) or the luminaire met, times the chain's factor."""
    n, nb, K = points.shape[0], ctx.nb, len(components)
    out = [np.zeros((n, nb)) for _ in range(K)]
    local = cosine_hemisphere(stratified(n, rays, rng)).reshape(-1, 3)
    nrm = np.repeat(np.asarray(normals, np.float64), rays, axis=0)
    d = to_world(local, nrm)
    o = np.repeat(np.asarray(points, np.float64), rays, axis=0) + ctx.geometry.eps * nrm
    owner = np.repeat(np.arange(n), rays)
    ends, emitted, nee = ctx.walk(o, d, np.ones((o.shape[0], nb)), owner, rng, components,
                                  nee=True, skip_first=True, exitance=True)
    for k in range(K):
        if ends["owner"] is not None:
            B = B_ext[np.where(ends["patch"] >= 0, ends["patch"], -1), k * nb:(k + 1) * nb]
            np.add.at(out[k], ends["owner"], B * ends["throughput"] / rays)
        for owner_k, L in (emitted[k], nee[k]):
            if owner_k.size:
                np.add.at(out[k], owner_k, np.pi * L / rays)
    return out
