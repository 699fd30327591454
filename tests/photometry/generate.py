"""Photometric files written from analytic intensity distributions, for tests and fixtures.

A :class:`Distribution` is smooth on the sphere below the horizon and zero
above it:

    I(C, g) = I0 cos^n g (1 + k sin^2 g + a sin g cos(C - phi) + b sin^2 g cos^2(C - psi))

for g < 90 degrees. ``sin g cos(C - phi)`` and ``sin^2 g cos^2(C - psi)`` are
the components of the direction vector (and their squares), so the
distribution has no kink at the nadir. Its flux is analytic:

    Phi = I0 [2 pi / (n + 1) + (2 pi k + pi b) 2 / ((n + 1)(n + 3))]

(the a term integrates to zero over C). With a != 0 it is symmetric only
about the plane C = phi (C0-C180 for phi = 0, C90-C270 for phi = 90), with
b != 0 about C = psi and psi + 90 too, so a mirrored or swapped symmetry
shows in the values.

:func:`ies_text` and :func:`ldt_text` write a distribution as an IES LM-63
or EULUMDAT file of a given symmetry case, storing exactly the planes the
format stores for it, values written with ``repr`` (exact round trip).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Distribution:
    """An analytic luminous intensity distribution in cd (see the module docstring)."""

    name: str
    i0: float = 100.0
    n: float = 1.0
    k: float = 0.0
    a: float = 0.0
    phi_deg: float = 0.0
    b: float = 0.0
    psi_deg: float = 0.0

    def __call__(self, c_deg, gamma_deg) -> np.ndarray:
        c = np.radians(np.asarray(c_deg, dtype=np.float64))
        g = np.radians(np.asarray(gamma_deg, dtype=np.float64))
        below = np.asarray(gamma_deg) < 90.0
        cos = np.where(below, np.cos(g), 0.0)
        s = np.sin(g)
        shape = (1.0 + self.k * s**2 + self.a * s * np.cos(c - np.radians(self.phi_deg))
                 + self.b * s**2 * np.cos(c - np.radians(self.psi_deg)) ** 2)
        return np.where(below, self.i0 * cos**self.n * shape, 0.0)

    @property
    def flux_lm(self) -> float:
        n = self.n
        return self.i0 * (2 * np.pi / (n + 1)
                          + (2 * np.pi * self.k + np.pi * self.b) * 2 / ((n + 1) * (n + 3)))


# One distribution per symmetry, each asymmetric in every way its symmetry allows.
ROTATIONAL = Distribution("rotational cos^1.5", i0=250.0, n=1.5)
BATWING = Distribution("batwing cos(g) (1 + 2 sin^2 g)", i0=1000.0, n=1.0, k=2.0)
C0_C180 = Distribution("C0-C180", i0=120.0, n=1.0, a=0.4, phi_deg=0.0, b=0.3, psi_deg=90.0)
C90_C270 = Distribution("C90-C270", i0=120.0, n=1.0, a=0.4, phi_deg=90.0, b=0.3, psi_deg=0.0)
QUADRANT = Distribution("quadrant", i0=80.0, n=2.0, b=0.8, psi_deg=0.0)
ASYMMETRIC = Distribution("no symmetry", i0=150.0, n=1.0, a=0.35, phi_deg=30.0, b=0.4,
                          psi_deg=60.0)

CASE_DISTRIBUTIONS = {
    "rotational": ROTATIONAL, "quadrant": QUADRANT, "C0-C180": C0_C180,
    "C90-C270": C90_C270, "none": ASYMMETRIC, "none-open": ASYMMETRIC,
}
"""For each IES horizontal-angle case ('none-open': 0 .. 345, no 360 plane)."""

ISYM_DISTRIBUTIONS = {0: ASYMMETRIC, 1: ROTATIONAL, 2: C0_C180, 3: C90_C270, 4: QUADRANT}


def _fmt(value: float) -> str:
    return repr(float(value))


def ies_horizontal_angles(case: str, c_step: float = 15.0) -> np.ndarray:
    """The horizontal angles an IES file lists for a symmetry case."""
    if case == "rotational":
        return np.array([0.0])
    last = {"quadrant": 90.0, "C0-C180": 180.0, "none": 360.0, "none-open": 360.0 - c_step}
    if case == "C90-C270":
        return np.arange(90.0, 270.0 + c_step / 2, c_step)
    return np.arange(0.0, last[case] + c_step / 2, c_step)


def ies_text(dist: Distribution, case: str, version: str = "IES:LM-63-2019",
             newline: str = "\n", multiplier: float = 1.0, ballast: float = 1.0,
             second: float = 1.0, lumens: float = -1.0, gamma_step: float = 5.0,
             gamma_max: float = 90.0, c_step: float = 15.0, per_line: int = 8,
             separator: str = " ", luminaire: str | None = None) -> str:
    """An IES LM-63 file of ``dist`` for a symmetry ``case`` of its horizontal angles.

    ``second`` is line 11's second number (the ballast-lamp photometric factor
    up to 1995, "future use" from 2002, where it is not applied). The values
    written are ``I / (multiplier * ballast * factor)``, so that a reader
    applying the standard's factors gets ``I`` back.
    """
    gamma = np.arange(0.0, gamma_max + gamma_step / 2, gamma_step)
    c = ies_horizontal_angles(case, c_step)
    applied = second if version in ("", "IESNA91", "IESNA:LM-63-1995") else 1.0
    values = dist(c[:, None], gamma[None, :]) / (multiplier * ballast * applied)
    lines = []
    if version:
        lines += [version, "[TEST] generated from an analytic distribution",
                  f"[LUMINAIRE] {luminaire or dist.name}", "[MANUFAC] spectral-rig tests"]
    else:  # LM-63-1986: free label lines
        lines += [f"Analytic distribution: {dist.name}", "spectral-rig tests"]
    lines.append("TILT=NONE")
    lines.append(" ".join(["1", "-1" if lumens == -1 else _fmt(lumens), _fmt(multiplier),
                           str(gamma.size), str(c.size), "1", "2", "0", "0", "0"]))
    lines.append(f"{_fmt(ballast)} {_fmt(second)} 20.0")

    def block(numbers):
        return [separator.join(_fmt(v) for v in numbers[k:k + per_line])
                for k in range(0, len(numbers), per_line)]

    lines += block(gamma)
    lines += block(c)
    for row in values:
        lines += block(row)
    return newline.join(lines) + newline


def ldt_planes(isym: int, mc: int) -> np.ndarray:
    """0-based indices of the C planes an EULUMDAT file stores, in file order."""
    if isym == 0:
        return np.arange(mc)
    if isym == 1:
        return np.array([0])
    if isym == 2:
        return np.arange(mc // 2 + 1)
    if isym == 3:
        return np.concatenate([np.arange(3 * mc // 4, mc), np.arange(mc // 4 + 1)])
    return np.arange(mc // 4 + 1)


def ldt_text(dist: Distribution, isym: int, newline: str = "\r\n",
             lamp_sets=((1, 1000.0),), conversion: float = 1.0, c_step: float = 15.0,
             gamma_step: float = 5.0, gamma_max: float = 180.0, mc: int | None = None,
             name: str = "generated.ldt", lorl: float = 100.0,
             luminaire: str | None = None) -> str:
    """An EULUMDAT file of ``dist`` with symmetry indicator ``isym``.

    ``lamp_sets`` is a sequence of ``(number of lamps, total flux lm)``; the
    first scales the intensities: ``cd/klm = I * 1000 / (flux * conversion)``.
    A negative number of lamps marks absolute photometry. ``mc`` defaults to
    ``360 / c_step`` (1 for Isym 1).
    """
    if mc is None:
        mc = 1 if isym == 1 else int(round(360.0 / c_step))
    dc = 0.0 if mc == 1 else 360.0 / mc
    c = np.arange(mc) * dc
    gamma = np.arange(0.0, gamma_max + gamma_step / 2, gamma_step)
    planes = ldt_planes(isym, mc)
    flux = lamp_sets[0][1]
    values = dist(c[planes][:, None], gamma[None, :]) * 1000.0 / (flux * conversion)
    lines = ["spectral-rig tests / analytic distribution / EULUMDAT", "1" if isym == 1 else "3",
             str(isym), str(mc), _fmt(dc), str(gamma.size), _fmt(gamma_step),
             "analytic", luminaire or dist.name, "0001", name, "2026-12-13 spectral-rig"]
    lines += ["100", "100", "50", "80", "80", "0", "0", "0", "0"]
    lines += ["100", _fmt(lorl), _fmt(conversion), "0", str(len(lamp_sets))]
    for lamps, set_flux in lamp_sets:
        lines += [str(lamps), "LED", _fmt(set_flux), "3000", "90", "20"]
    lines += ["0.5"] * 10
    lines += [_fmt(v) for v in c]
    lines += [_fmt(v) for v in gamma]
    lines += [_fmt(v) for v in values.ravel()]
    return newline.join(lines) + newline
