"""The camera: a pinhole's parameters and its rays, in one place.

:class:`PinholeCamera` is part of the scene model (plain data, checked on construction);
:func:`camera_rays` gives the rays of any rows of its image, stratified within each pixel,
for the pixel stage of every integrator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sim.errors import SceneError
from sim.render.sampling import stratified
from sim.render.scene import _unit, _vector


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera; ``fov_deg`` is the full angle across the image's smaller side."""

    position: np.ndarray
    look_at: np.ndarray
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    fov_deg: float = 40.0
    width: int = 256
    height: int = 256

    def __post_init__(self):
        object.__setattr__(self, "position", _vector(self.position, "camera position"))
        object.__setattr__(self, "look_at", _vector(self.look_at, "camera look_at"))
        object.__setattr__(self, "up", _unit(self.up, "camera up"))
        forward = self.look_at - self.position
        if not np.linalg.norm(forward) > 0:
            raise SceneError("camera: look_at equals position; expected a point to look at")
        if np.linalg.norm(np.cross(forward / np.linalg.norm(forward), self.up)) < 1e-6:
            raise SceneError("camera: up is parallel to the viewing direction")
        if not 0 < self.fov_deg < 180:
            raise SceneError(f"camera fov_deg = {self.fov_deg}: expected 0 < fov_deg < 180")
        for key in ("width", "height"):
            value = getattr(self, key)
            if int(value) != value or not 1 <= value <= 16384:
                raise SceneError(f"camera {key} = {value!r}: expected a whole number 1..16384")

    def basis(self) -> np.ndarray:
        """(3, 3) rows right, up, forward (unit vectors)."""
        forward = self.look_at - self.position
        forward = forward / np.linalg.norm(forward)
        right = np.cross(forward, self.up)
        right /= np.linalg.norm(right)
        return np.stack([right, np.cross(right, forward), forward])


def camera_rays(camera, spp: int, rows: slice, rng: np.random.Generator):
    """Origins, directions (n, 3) and pixel indices (n,) for image rows ``rows``; the
    samples of a pixel are consecutive and stratified over its area."""
    W, H = camera.width, camera.height
    right, up, forward = camera.basis()
    scale = np.tan(np.radians(camera.fov_deg) / 2.0) / (min(W, H) / 2.0)
    r = np.arange(rows.start, rows.stop)
    pixel = (r[:, None] * W + np.arange(W)[None, :]).reshape(-1)
    jitter = stratified(pixel.size, spp, rng)  # (n_pixels, spp, 2)
    # float32 from here, as Embree takes the rays
    x = (((pixel % W)[:, None] + jitter[..., 0]) - W / 2.0).astype(np.float32) * np.float32(scale)
    y = (H / 2.0 - ((pixel // W)[:, None] + jitter[..., 1])).astype(np.float32) \
        * np.float32(scale)
    basis = np.stack([right, up, forward]).astype(np.float32)
    d = np.stack([x, y, np.ones_like(x)], axis=-1).reshape(-1, 3) @ basis
    d /= np.sqrt(np.einsum("ij,ij->i", d, d))[:, None]
    origins = np.broadcast_to(camera.position.astype(np.float32), d.shape)
    return origins, d, np.repeat(pixel, spp)
