"""A setting's image from the transport's fragment coefficients: each fixture at its levels.

:class:`~sim.synthesis.channels.FixtureSynthesis` forms images of *settings* (each fixture at
its own levels) here, not from per-(fixture, channel) basis images: those grow with the
fixtures and with the characterisation's rank (16 fixtures of the synthetic luminaire:
273 images, 161 MB; a measured characterisation, 51-64 a channel: about 230 a fixture),
while this depends on neither.

A fragment (a pixel and a material ``m`` seen in it) of component ``k`` has the direct
coefficient ``c0_k`` and the interreflected ``c_kb`` over the kept bands ``b``
(:mod:`sim.render.solved`); with the component's colour weights ``w_k`` at the setting
(``A_km = w_k[m, 0]``, ``W_kmb = w_k[m, 1 + b]``) its value is
``XYZ = 1/pi sum_k (c0_k A_km + sum_b c_kb W_kmb)``. So per fragment:

- the direct part exactly: the (F, K) direct coefficients of the K components times their
  (K, 3) weights ``A_km``;
- the interreflected part through a truncated SVD per material: the (F_m, K * B)
  interreflected coefficients ``X_m`` of the material's fragments are projected onto their
  leading right singular vectors ``V_m`` (rank: the singular values above
  :data:`SVD_TOLERANCE` of the largest), ``X_m ~ (X_m V_m) V_m^T``; a setting costs
  ``V_m^T W_m`` ((r_m, K * B) by (K * B, 3)), then one (F_m, K + r_m) by (K + r_m, 3)
  product per material, the fragments summed per pixel (a sparse product), the luminaires
  seen (their emission times the unit reflectance's whole-grid weight) and the fixed
  spectra's constant image added.

The bound: a fragment's interreflected part differs from the untruncated one by at most
``|x_i (I - V_m V_m^T) w| <= e_m |w_c|`` per channel ``c`` (Cauchy-Schwarz), ``e_m`` the
largest residual row norm of the material (:attr:`FragmentImages.residuals`, at most the
first dropped singular value, so at most :data:`SVD_TOLERANCE` of the largest), ``w_c``
the setting's (K * B,) interreflected weights of that material; :meth:`bound` sums it
over each pixel's fragments. Add float32 rounding of the products (a few 1e-7 of the
pixel). The colour weights themselves are exact (:meth:`SolvedTransport.weights` of each
component's spectrum at the setting), not the per-channel SVD of the basis images.
"""

from __future__ import annotations

import numpy as np
from scipy import sparse

from sim.render.bands import observer_constant, observer_functions

SVD_TOLERANCE = 1e-6
"""Singular values of a material's interreflected coefficients kept: above this share of
its largest."""


def shared_fragments(solved, members):
    """``(pixel (F,), material (F,), [per member (F, 1 + kept) coefficients])`` on the union
    of the members' fragments, sorted by material (the transport's own order when they all
    share one, as :func:`sim.render.light_transport` solves them)."""
    comps = [solved.components[k] for k in members]
    first = comps[0]
    if all(np.array_equal(c.fragment_pixel, first.fragment_pixel)
           and np.array_equal(c.fragment_material, first.fragment_material) for c in comps):
        return (first.fragment_pixel, first.fragment_material,
                [c.fragment_coef for c in comps])
    n = solved.width * solved.height
    keys = [c.fragment_material.astype(np.int64) * n + c.fragment_pixel for c in comps]
    union, inverse = np.unique(np.concatenate(keys), return_inverse=True)
    coefs, start = [], 0
    for c, key in zip(comps, keys, strict=True):
        out = np.zeros((union.size, c.fragment_coef.shape[1]), np.float32)
        np.add.at(out, inverse[start:start + key.size], c.fragment_coef)
        coefs.append(out)
        start += key.size
    return (union % n).astype(np.int32), (union // n).astype(np.int16), coefs


PRODUCT_LIMIT = 1 << 19
"""Multiply-adds of one matrix product call in :func:`product`."""


def product(a, b) -> np.ndarray:
    """``a @ b`` (2-D) in calls of at most :data:`PRODUCT_LIMIT` multiply-adds, along the
    longer side: OpenBLAS takes larger products on several threads, and those narrow
    products (a few columns) are memory bound, gain nothing from threads and lose much when
    the cores are shared (27,099 x 88 by 88 x 3 at load 5 on 2 cores: 8-12 ms in one call,
    1.2 ms in chunks)."""
    (m, k), n = a.shape, b.shape[1]
    out = np.empty((m, n), np.result_type(a, b))
    if m * k * n <= PRODUCT_LIMIT:
        return np.matmul(a, b, out=out)
    if m >= n:
        step = max(1, PRODUCT_LIMIT // (k * n))
        for s in range(0, m, step):
            np.matmul(a[s:s + step], b, out=out[s:s + step])
    else:
        step = max(1, PRODUCT_LIMIT // (k * m))
        for s in range(0, n, step):
            np.matmul(a, b[:, s:s + step], out=out[:, s:s + step])
    return out


CHUNK_ROWS = 8192
"""Fragments taken at once while the SVDs are formed (bounds the float64 copies)."""


def _interreflected(coefs, rows) -> np.ndarray:
    """(rows, K * B) float64: the members' interreflected coefficients side by side."""
    return np.concatenate([c[rows, 1:] for c in coefs], axis=1, dtype=np.float64)


class FragmentImages:
    """Images of the ``"channels"`` components ``members`` (indices into
    ``solved.components``) from per-member colour weights; see the module docstring.

    ``tolerance``: the singular values kept (:data:`SVD_TOLERANCE`). Built once (the SVDs:
    a (K * B)-square Gram matrix per material); :meth:`image` then costs a few small
    products."""

    def __init__(self, solved, members, observer=None, tolerance: float = SVD_TOLERANCE):
        self.solved, self.members, self.observer = solved, tuple(members), observer
        pixel, material, coefs = shared_fragments(solved, self.members)
        n_pixels = solved.width * solved.height
        K = len(self.members)
        self.materials = np.unique(material)
        unit = len(solved.material_names) + 1
        weighed = np.concatenate([self.materials, [unit]])
        bands = solved.bands
        cmf = observer_functions(bands.grid, observer) * bands.grid.step_nm
        self._rho_cmf = solved.reflectances[weighed][:, :, None] * cmf  # (M' + 1, W, 3)
        self._band_starts = bands.starts
        self._kept = np.flatnonzero(solved.band_keep)
        bounds = np.searchsorted(material, np.concatenate([self.materials,
                                                           [np.iinfo(np.int16).max]]))
        self.blocks, self.vectors, self.ranks, self.residuals = [], [], [], []
        for i in range(self.materials.size):
            a, b = bounds[i], bounds[i + 1]
            chunks = [slice(s, min(s + CHUNK_ROWS, b)) for s in range(a, b, CHUNK_ROWS)]
            gram = 0.0
            for rows in chunks:
                X = _interreflected(coefs, rows)
                gram = gram + X.T @ X
            values, vectors = np.linalg.eigh(gram)  # ascending
            sigma = np.sqrt(np.clip(values[::-1], 0.0, None))
            rank = int(np.count_nonzero(sigma > tolerance * sigma[0])) if sigma[0] > 0 else 0
            V = vectors[:, ::-1][:, :rank]
            block = np.empty((b - a, K + rank), np.float32)
            worst2 = 0.0
            for rows in chunks:
                X = _interreflected(coefs, rows)
                projected = X @ V
                left2 = np.einsum("ij,ij->i", X, X) - np.einsum("ij,ij->i", projected,
                                                                 projected)
                worst2 = max(worst2, float(left2.max(initial=0.0)))
                out = block[rows.start - a:rows.stop - a]
                out[:, :K] = np.stack([c[rows, 0] for c in coefs], axis=1)
                out[:, K:] = projected
            self.blocks.append(block)
            self.vectors.append(np.ascontiguousarray(V.T))  # (rank, K * B) float64
            self.ranks.append(rank)
            self.residuals.append(float(np.sqrt(max(worst2, 0.0))))
        self.gather = sparse.csr_matrix(
            (np.full(pixel.size, 1.0 / np.pi, np.float32), (pixel, np.arange(pixel.size))),
            shape=(n_pixels, pixel.size))
        emission = np.stack([solved.components[k].emission for k in self.members], axis=1)
        self.emitters = np.flatnonzero(emission.any(axis=1))
        self.emission = emission[self.emitters].astype(np.float64)  # (P_e, K)
        self.constant = observer_constant(observer)
        self._bounds = bounds

    @property
    def nbytes(self) -> int:
        """Bytes of what an image reads: the blocks, the vectors, the gather, the emission."""
        return (sum(b.nbytes for b in self.blocks) + sum(v.nbytes for v in self.vectors)
                + self.gather.data.nbytes + self.gather.indices.nbytes
                + self.gather.indptr.nbytes + self.emission.nbytes)

    def member_weights(self, spectra) -> np.ndarray:
        """(K, N, M' + 1, 1 + kept, 3) colour weights of the members' spectra (K, N, W) per
        unit weight (each member's factor folded in), for :attr:`materials` and the unit
        reflectance last: :meth:`SolvedTransport.weights` (to float64 rounding)."""
        weighted = np.asarray(spectra, np.float64)[..., np.newaxis, :, np.newaxis] \
            * self._rho_cmf
        per_band = np.add.reduceat(weighted, self._band_starts, axis=-2)
        return np.concatenate([per_band.sum(axis=-2, keepdims=True),
                               per_band[..., self._kept, :]], axis=-2)

    def image(self, weights) -> np.ndarray:
        """(N, H * W, 3) float32 image of the members at colour weights (K, N, M' + 1,
        1 + kept, 3) (:meth:`member_weights`), without the fixed components."""
        K, N = weights.shape[:2]
        frag = np.empty((self.gather.shape[1], 3 * N), np.float32)
        for i, (block, V) in enumerate(zip(self.blocks, self.vectors, strict=True)):
            w = weights[:, :, i]  # (K, N, 1 + kept, 3)
            direct = w[:, :, 0].reshape(K, 3 * N)
            inter = w[:, :, 1:].transpose(0, 2, 1, 3).reshape(-1, 3 * N)  # (K * B, 3N)
            right = np.concatenate([direct, product(V, inter)]).astype(np.float32)
            frag[self._bounds[i]:self._bounds[i + 1]] = product(block, right)
        out = self.gather @ frag  # (H * W, 3N) float32
        seen = weights[:, :, -1, 0].reshape(K, 3 * N)
        out[self.emitters] += product(self.emission, seen).astype(np.float32)
        if self.constant != 1.0:
            out *= np.float32(self.constant)
        return out.reshape(-1, N, 3).transpose(1, 0, 2)

    def bound(self, weights) -> np.ndarray:
        """(N, H * W, 3) the truncation's bound at colour weights (see the module
        docstring): per pixel the sum over its fragments of ``e_m |w_c| / pi``, times the
        observer's constant."""
        K, N = weights.shape[:2]
        frag = np.empty((self.gather.shape[1], 3 * N))
        for i, e in enumerate(self.residuals):
            inter = weights[:, :, i, 1:].transpose(0, 2, 1, 3).reshape(-1, 3 * N)
            frag[self._bounds[i]:self._bounds[i + 1]] = e * np.sqrt((inter ** 2).sum(axis=0))
        out = (self.gather.astype(np.float64) @ frag) * abs(self.constant)
        return out.reshape(-1, N, 3).transpose(1, 0, 2)
