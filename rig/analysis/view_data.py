"""What ``rig view``'s page computes with: basis images small enough to embed, per-level
sensor tables, the Planckian table of its CCT.

The page makes a pattern's image as :class:`sim.render.solved.ChannelSynthesis` does, a
weighted sum of basis images: the constant (dark and fixed-spectrum) image plus, for each
channel, its coefficients at its level times its images. The synthesis keeps each
channel's rank where every level's colour weights are within 1e-6 (51-64 images a channel
for a measured characterisation): too many to embed. :func:`page_basis` keeps the leading
``r_c`` of each channel's images (the SVD orders them by what they carry), stored as
float16 each scaled to its largest magnitude, with ``r_c`` the smallest rank whose image,
as the page forms it (float16 included), is within :data:`CHANNEL_DELTA_E00` of the
full-rank image at every test level of that channel alone (the worst case: with other
channels on the exposure grows and hides a channel's residual). :func:`basis_check` then
states the page's error against the exact 1 nm synthesis on a set of patterns; the page
says both.

Colour differences of images are CIEDE2000 per pixel in CIELAB relative to the image's
white as ``rig render`` shows it: D65 at the luminance of the automatic exposure (the 99th
percentile of the pixels that see no luminaire), over those pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rig.io.images import default_exposure
from sim.colour.difference import image_delta_E00
from sim.synthesis.channels import ChannelSynthesis

PAGE_DELTA_E00 = 0.2
"""The stated bound: the page's image against the exact 1 nm synthesis, ΔE00 per pixel."""
CHANNEL_DELTA_E00 = 0.1
"""Each channel's truncation and float16 share of :data:`PAGE_DELTA_E00` (half: the
channels' residuals add where several are on)."""
TEST_LEVELS = (1, 2, 5, 10, 20, 50, 100, 200, 350, 500, 700, 850, 1000)
"""Levels at which each channel alone is checked (those above its highest are left out)."""


class ImageReference:
    """An (n, 3) XYZ reference image in CIELAB, relative to D65 at its automatic exposure,
    over the pixels of ``mask`` (those that see no luminaire): :meth:`delta_E00` of other
    images against it, per pixel."""

    def __init__(self, reference, mask):
        self.mask = mask
        self.exposure = default_exposure(reference, ~mask)
        self.reference = np.asarray(reference, np.float64)[mask]

    def delta_E00(self, XYZ) -> np.ndarray:
        return image_delta_E00(np.asarray(XYZ, np.float64)[self.mask], self.reference,
                               self.exposure)


@dataclass(frozen=True)
class PageBasis:
    """The page's basis: ``images`` (K, H * W * 3) float16, each of largest magnitude 1;
    the constant image is ``scale0 * images[0]``; channel ``c``'s level ``L`` adds
    ``coefficients[c][L] @ images[rows of c]`` (the scales folded in)."""

    images: np.ndarray
    scale0: float
    coefficients: list
    ranks: list
    full_ranks: list
    channel_worst: list
    """Per channel, the largest ΔE00 of its truncated image against its full-rank one."""

    def weights(self, levels) -> np.ndarray:
        """(K,) weights of the images for one pattern (C,)."""
        parts = [np.array([self.scale0])]
        parts += [table[int(level)] for table, level in zip(self.coefficients, levels,
                                                             strict=True)]
        return np.concatenate(parts)

    def image(self, levels) -> np.ndarray:
        """(H * W, 3) XYZ of one pattern as the page forms it."""
        return (self.weights(levels).astype(np.float32) @ self.images).reshape(-1, 3)


def _quantise(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    scale = np.abs(rows).max(axis=1)
    scale = np.where(scale > 0, scale, 1.0)
    return (rows / scale[:, None]).astype(np.float16), scale


CANDIDATE_TOLERANCE = 1e-4
"""Largest relative residual of a level's colour weights in the candidate images: far
below what the page keeps (a few 1e-3), so that they stand for the full rank."""


class CandidateSynthesis(ChannelSynthesis):
    """The ChannelSynthesis whose images the page's are chosen from: its
    :attr:`~sim.render.solved.ChannelSynthesis.IMAGE_TOLERANCE` loosened to
    :data:`CANDIDATE_TOLERANCE` (ranks 15-26 a channel instead of 51-64 for the virtual
    lab's characterisation, a third of the images to form; the page keeps fewer still)."""

    IMAGE_TOLERANCE = CANDIDATE_TOLERANCE


def page_basis(synthesis, levels_checked=TEST_LEVELS, bound=CHANNEL_DELTA_E00) -> PageBasis:
    """The truncated, float16 basis of ``synthesis`` (a ChannelSynthesis, CIE observer, as
    :class:`CandidateSynthesis` makes it); see the module docstring."""
    full = synthesis.image_basis()
    images, coefficients, full_ranks = full["images"], full["coefficients"], full["ranks"]
    mask = ~synthesis.solved.luminaire_pixels().reshape(-1)
    constant = images[0].astype(np.float64)
    q0, s0 = _quantise(images[:1])
    constant_q = q0[0].astype(np.float64) * s0[0]
    starts = np.cumsum([1, *full_ranks])
    kept, tables, ranks, worst_all = [q0], [], [], []
    for c, rank in enumerate(full_ranks):
        rows = images[starts[c]:starts[c] + rank].astype(np.float64)
        q, scale = _quantise(rows)
        dequantised = q.astype(np.float64) * scale[:, None]
        coef = coefficients[c].astype(np.float64)
        levels = [L for L in levels_checked if L < coef.shape[0]]
        # the channel alone at each test level: all candidate images against the first r
        references = {L: ImageReference((constant + coef[L] @ rows).reshape(-1, 3), mask)
                      for L in levels}
        r, worst = 0, 0.0
        while r <= rank:
            worst = 0.0
            for L in sorted(levels, key=lambda L: L != levels[0]):
                dE = float(references[L].delta_E00(
                    (constant_q + coef[L, :r] @ dequantised[:r]).reshape(-1, 3)).max())
                worst = max(worst, dE)
                if dE > bound:
                    levels.remove(L)
                    levels.insert(0, L)  # the level that failed is tried first next time
                    break
            else:
                break
            r += 1
        r = min(r, rank)
        ranks.append(r)
        worst_all.append(worst)
        kept.append(q[:r])
        tables.append(np.ascontiguousarray(coef[:, :r] * scale[:r], np.float32))
    return PageBasis(np.ascontiguousarray(np.concatenate(kept)), float(s0[0]), tables, ranks,
                     list(full_ranks), worst_all)


def check_patterns(model, seed: int = 20) -> np.ndarray:
    """(N, C) patterns the page's error is stated on: the study's two, all channels at
    their highest, each channel alone at its highest and at a tenth, all at 1 %, and six
    drawn at random (seeded)."""
    from rig.analysis.pattern_images import STUDY_PATTERNS

    top = np.asarray(model.highest_level)
    rows = [np.minimum(p, top) for p in STUDY_PATTERNS] + [top, np.maximum(top // 100, 1)]
    for c in range(top.size):
        for fraction in (1, 10):
            row = np.zeros_like(top)
            row[c] = max(top[c] // fraction, 1)
            rows.append(row)
    rng = np.random.default_rng(seed)
    rows += list(rng.integers(0, top + 1, size=(6, top.size)))
    return np.array(rows, dtype=np.int64)


def basis_check(synthesis, basis: PageBasis, patterns) -> dict:
    """The page's image against the exact 1 nm synthesis on ``patterns``: the largest and
    the mean per-pixel ΔE00 (see the module docstring)."""
    mask = ~synthesis.solved.luminaire_pixels().reshape(-1)
    worst, means = [], []
    for levels in patterns:
        exact = ImageReference(synthesis.image_XYZ_exact(levels).reshape(-1, 3), mask)
        dE = exact.delta_E00(basis.image(levels))
        worst.append(float(dE.max()))
        means.append(float(dE.mean()))
    return {"patterns": len(worst), "max": max(worst), "mean": float(np.mean(means)),
            "worst_pattern": [int(v) for v in patterns[int(np.argmax(worst))]]}


def level_tables(model, values) -> tuple[np.ndarray, np.ndarray]:
    """The dark's (...) and each channel's net (C, L + 1, ...) of ``values(levels (N, C))``
    (an array (N, ...)) at each of its levels, 0 above its highest: anything linear in the
    pattern's spectrum (sensor XYZ, the pattern's XYZ, its spectrum) is then the dark's plus
    each channel's at its level, as :meth:`ChannelSynthesis.sensor_XYZ` forms it."""
    top = np.asarray(model.highest_level)
    dark = np.asarray(values(np.zeros((1, top.size), np.int64)))[0]
    table = np.zeros((top.size, model.max_level + 1) + dark.shape)
    for c in range(top.size):
        levels = np.zeros((top[c] + 1, top.size), np.int64)
        levels[:, c] = np.arange(top[c] + 1)
        table[c, : top[c] + 1] = np.asarray(values(levels)) - dark
    return dark, table


def planckian_uv_table() -> np.ndarray:
    """(N, 3) T (K), u, v of the Planckian locus as colour-science's Ohno (2013) CCT takes
    it (CIE 1931 2°, 1000-100000 K, spacing 1.001), so the page's CCT and Duv are
    colour-science's."""
    from colour.temperature.ohno2013 import (
        CCT_DEFAULT_SPACING_OHNO2013,
        CCT_MAXIMAL_OHNO2013,
        CCT_MINIMAL_OHNO2013,
        handle_spectral_arguments,
        planckian_table,
    )

    cmfs, _ = handle_spectral_arguments(None)
    return planckian_table(cmfs, CCT_MINIMAL_OHNO2013, CCT_MAXIMAL_OHNO2013,
                           CCT_DEFAULT_SPACING_OHNO2013)
