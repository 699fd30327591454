"""INTERIM (removed when branch i24-bsdf is merged): a minimal BSDF to the issue-24
contract, so that the glossy transport can be built and tested before sim/render/bsdf.py
exists. Smooth mirror, smooth glass (thin or solid), GGX conductor and plastic; directions
in the local frame (z the normal on wo's side)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.render.scene import Material


@dataclass(frozen=True)
class InterimMaterial(Material):
    """A Material with the contract's fields (until the real dataclass has them)."""

    model: str = "diffuse"
    roughness: float = 0.0
    ior: float = 1.5
    eta: np.ndarray | None = None
    k: np.ndarray | None = None
    metal: str | None = None
    thin: bool = False

    @property
    def is_diffuse(self) -> bool:
        return self.model == "diffuse"


def fresnel_dielectric(cos_i, eta):
    cos_i = np.clip(cos_i, 0.0, 1.0)
    sin_t2 = (1.0 - cos_i ** 2) / eta ** 2
    cos_t = np.sqrt(np.clip(1.0 - sin_t2, 0.0, None))
    rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t)
    rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t)
    return np.where(sin_t2 >= 1.0, 1.0, 0.5 * (rs * rs + rp * rp))


def fresnel_conductor(cos_i, eta, k):
    c = np.clip(cos_i, 0.0, 1.0)[:, None]
    n = eta[None] + 1j * k[None]
    s2 = 1 - c ** 2
    ct = np.sqrt(1 - s2 / n ** 2)
    rs = (c - n * ct) / (c + n * ct)
    rp = (n * c - ct) / (n * c + ct)
    return 0.5 * (np.abs(rs) ** 2 + np.abs(rp) ** 2)


def ggx_d(cos_h, a):
    c2 = cos_h ** 2
    return 1.0 / (np.pi * a * a * (c2 + (1 - c2) / (a * a)) ** 2 + 1e-300) * (cos_h > 0)


def ggx_g1(cos_v, a):
    c2 = np.clip(cos_v ** 2, 1e-12, 1.0)
    return 2.0 / (1.0 + np.sqrt(1.0 + a * a * (1 - c2) / c2))


class InterimBSDF:
    def __init__(self, material, spectral=None):
        self.model = material.model
        self.m = material
        avg = (lambda x: np.asarray(x, float)) if spectral is None else \
            (lambda x: np.asarray(spectral) @ np.asarray(x, float))
        self.S = 401 if spectral is None else np.asarray(spectral).shape[0]
        self.rho = avg(material.reflectance)
        self.eta_k = None
        if self.model == "conductor":
            self.eta_k = (avg(material.eta), avg(material.k))
        self.alpha = float(material.roughness)
        self.delta = self.model in ("mirror", "glass") or (
            self.model == "conductor" and self.alpha == 0)
        self.has_glossy = self.model != "diffuse"

    def _F(self, cos):
        if self.model == "conductor":
            return fresnel_conductor(cos, *self.eta_k)
        if self.model == "mirror":
            return np.broadcast_to(self.rho, (cos.size, self.S))
        return np.repeat(fresnel_dielectric(cos, self.m.ior)[:, None], self.S, axis=1)

    def diffuse_weight(self, wo, wi):
        if self.model == "diffuse":
            return np.ones(wo.shape[0])
        if self.model != "plastic":
            return np.zeros(wo.shape[0])
        eta = self.m.ior
        return ((1 - fresnel_dielectric(np.abs(wi[:, 2]), eta))
                * (1 - fresnel_dielectric(wo[:, 2], eta)) / (eta ** 2 * (1 - self.fdr_int())))

    def fdr_int(self):
        mu = (np.arange(2000) + 0.5) / 2000
        # internal diffuse Fresnel reflectance: light inside hitting the coating from below
        return float(2 * np.mean(fresnel_dielectric(mu, 1 / self.m.ior) * mu))

    def diffuse_albedo_scale(self):
        mu = (np.arange(256) + 0.5) / 256
        wi = np.stack([np.sqrt(1 - mu ** 2), 0 * mu, mu], 1)
        wo = np.tile([[0.0, 0.0, 1.0]], (256, 1))
        return float(2 * np.mean(self.diffuse_weight(wo, wi) * mu))

    def eval(self, wo, wi):
        n = wo.shape[0]
        if self.delta or self.model == "diffuse":
            return np.zeros((n, self.S))
        up = wi[:, 2] > 0
        h = wo + wi
        h /= np.linalg.norm(h, axis=1, keepdims=True) + 1e-300
        a = self.alpha
        D = ggx_d(h[:, 2], a)
        G = ggx_g1(wo[:, 2], a) * ggx_g1(np.abs(wi[:, 2]), a)
        F = self._F(np.einsum("ij,ij->i", wo, h))
        f = (D * G / (4 * wo[:, 2] + 1e-300))[:, None] * F
        return np.where(up[:, None], f, 0.0)

    def pdf(self, wo, wi):
        if self.delta or self.model == "diffuse":
            return np.zeros(wo.shape[0])
        h = wo + wi
        h /= np.linalg.norm(h, axis=1, keepdims=True) + 1e-300
        p = ggx_d(h[:, 2], self.alpha) * h[:, 2] / (4 * np.abs(np.einsum("ij,ij->i", wo, h))
                                                    + 1e-300)
        return np.where(wi[:, 2] > 0, p, 0.0)

    def sample(self, wo, u):
        n = wo.shape[0]
        if self.model == "glass":
            R = fresnel_dielectric(wo[:, 2], self.m.ior)
            if self.m.thin:
                R = np.where(R < 1, 2 * R / (1 + R), 1.0)
                reflect = u[:, 0] < R
                wi = np.where(reflect[:, None], wo * [-1, -1, 1], -wo)
            else:
                reflect = u[:, 0] < R
                eta = self.m.ior  # wo outside (z up) is on the exterior for this interim one
                sin_t2 = (1 - wo[:, 2] ** 2) / eta ** 2
                cos_t = np.sqrt(np.clip(1 - sin_t2, 0, None))
                t = np.stack([-wo[:, 0] / eta, -wo[:, 1] / eta, -cos_t], 1)
                wi = np.where(reflect[:, None], wo * [-1, -1, 1], t)
            return wi, np.ones((n, self.S)), np.zeros(n), np.ones(n, bool)
        if self.delta:
            wi = wo * [-1, -1, 1]
            return wi, np.array(self._F(wo[:, 2]), float), np.zeros(n), np.ones(n, bool)
        a = self.alpha
        t2 = a * a * u[:, 0] / (1 - u[:, 0])
        ch = 1 / np.sqrt(1 + t2)
        sh = np.sqrt(1 - ch * ch)
        ph = 2 * np.pi * u[:, 1]
        h = np.stack([sh * np.cos(ph), sh * np.sin(ph), ch], 1)
        wi = 2 * np.einsum("ij,ij->i", wo, h)[:, None] * h - wo
        p = self.pdf(wo, wi)
        f = self.eval(wo, wi)
        ok = (wi[:, 2] > 0) & (p > 0)
        w = np.where(ok[:, None], f / np.where(p > 0, p, 1)[:, None], 0.0)
        return wi, w, p, np.zeros(n, bool)


def bsdf_of(material, spectral=None):
    return InterimBSDF(material, spectral)
