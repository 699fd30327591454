"""Fresnel reflectance of smooth interfaces, unpolarised, vectorised on any shape.

- :func:`fresnel_dielectric`: a dielectric interface of relative index ``eta``
  (transmitted side over incident side), with total internal reflection;
- :func:`fresnel_conductor`: a metal of complex index ``eta + i k`` seen from a
  vacuum, exact (the complex Snell law, not Schlick's or the common
  ``k``-only approximation), as Mitsuba 3's ``conductor`` and ``roughconductor``;
- :func:`thin_pane_reflectance`: a thin pane's two faces with all internal
  reflections summed incoherently, as Mitsuba 3's ``thindielectric``.

References: M. Born and E. Wolf, *Principles of Optics*, 7th ed., sections
1.5.2 (dielectric) and 14.2 (absorbing media).
"""

from __future__ import annotations

import numpy as np


def fresnel_dielectric(cos_theta_i, eta) -> tuple[np.ndarray, np.ndarray]:
    """Reflectance (same shape) and the cosine of the refracted angle (>= 0; 0 under total
    internal reflection) of light arriving at ``|cos_theta_i|`` on an interface of relative
    index ``eta`` = n_t / n_i.

    >>> round(float(fresnel_dielectric(1.0, 1.5)[0]), 12)  # ((n - 1) / (n + 1))^2
    0.04
    """
    cos_i = np.clip(np.abs(np.asarray(cos_theta_i, dtype=np.float64)), 0.0, 1.0)
    eta = np.asarray(eta, dtype=np.float64)
    sin_t2 = (1.0 - cos_i * cos_i) / (eta * eta)
    tir = sin_t2 >= 1.0
    cos_t = np.sqrt(np.maximum(1.0 - sin_t2, 0.0))
    # the s and p amplitude ratios; both denominators are > 0 for eta > 0 unless
    # cos_i = cos_t = 0 (grazing and TIR), where r = 1
    den_s = cos_i + eta * cos_t
    den_p = eta * cos_i + cos_t
    safe = ~tir & (den_s > 0) & (den_p > 0)
    r_s = np.where(safe, (cos_i - eta * cos_t) / np.where(safe, den_s, 1.0), 1.0)
    r_p = np.where(safe, (eta * cos_i - cos_t) / np.where(safe, den_p, 1.0), 1.0)
    reflectance = np.where(tir, 1.0, 0.5 * (r_s * r_s + r_p * r_p))
    return reflectance, np.where(tir, 0.0, cos_t)


def fresnel_conductor(cos_theta_i, eta, k) -> np.ndarray:
    """Reflectance of a metal of complex index ``eta + i k`` at ``|cos_theta_i|``; the
    arrays broadcast (e.g. cosines (n, 1) against eta, k (W,) give (n, W)).

    >>> R = fresnel_conductor(1.0, 0.2, 3.0)  # |(N - 1) / (N + 1)|^2 at normal incidence
    >>> round(float(R), 6) == round(((0.2 - 1) ** 2 + 9) / ((0.2 + 1) ** 2 + 9), 6)
    True
    """
    cos_i = np.clip(np.abs(np.asarray(cos_theta_i, dtype=np.float64)), 0.0, 1.0)
    index = np.asarray(eta, dtype=np.float64) + 1j * np.asarray(k, dtype=np.float64)
    sin_i2 = 1.0 - cos_i * cos_i
    # the complex Snell law: N cos_t = sqrt(N^2 - sin_i^2), on the branch with Im >= 0
    n_cos_t = np.sqrt(index * index - sin_i2)
    r_s = (cos_i - n_cos_t) / (cos_i + n_cos_t)
    # r_p = (N^2 cos_i - N cos_t) / (N^2 cos_i + N cos_t), the form that needs no division
    # by N cos_t (zero for no real metal) and is exact for any k >= 0
    r_p = (index * index * cos_i - n_cos_t) / (index * index * cos_i + n_cos_t)
    return 0.5 * (np.abs(r_s) ** 2 + np.abs(r_p) ** 2)


def thin_pane_reflectance(cos_theta_i, eta) -> np.ndarray:
    """Reflectance of a thin non-absorbing pane of index ``eta`` (both faces, every internal
    reflection, incoherent): ``R + T^2 R / (1 - R^2)`` with ``R`` one face's Fresnel
    reflectance and ``T = 1 - R``; the pane transmits the rest, undeviated.

    >>> round(1 - float(thin_pane_reflectance(1.0, 1.5)), 6)  # 2 n / (n^2 + 1)
    0.923077
    """
    r, _ = fresnel_dielectric(cos_theta_i, eta)
    t = 1.0 - r
    # r = 1 only at grazing incidence, where the sum is 1 as well
    return np.where(r < 1.0, r + t * t * r / np.where(r < 1.0, 1.0 - r * r, 1.0), 1.0)
