"""The compiled ray kernel (``kernel.c``): Embree 4 queries with the work around each ray.

Tracing through embreex's ``run()`` leaves numpy to do the work around each
ray (a direction per ray turned into a frame, origins repeated, shadow rays
normalised, the side and patch of a hit picked), which cost about as much as
Embree's traversal itself. ``kernel.c`` does that work in the tracing loop, on
the Embree library that embreex bundles (bound with ``dlopen``; no Embree
headers are needed).

It is built when the package is built (``setup.py``: ``pip install``, the wheel,
the editable install), into ``librigkernel.so`` (``.dylib`` on macOS) beside this
module, with a record of its SHA-256 and of the ``kernel.c`` it came from; no
compiler runs when the package is used. :func:`load_kernel` opens that file and
no other, and only after :func:`sim.render.kernel_files.verify` passes (this
user's or root's, writable by no one else, the recorded hashes), then loads it
through ``ctypes`` (whose calls release the GIL). Where it was not built (no
compiler at install), fails a check or fails to bind (any error), or with
``SPECTRAL_RIG_KERNEL=off``, :func:`load_kernel` gives ``None`` and
:class:`~sim.render.raytrace.RayTracer` does the same queries through embreex and
numpy: the same rays and the same hits, only slower (a test holds the two to each
other); :func:`kernel_status` says which, and why.
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading
from pathlib import Path

import numpy as np

from sim.render.kernel_files import library_name, verify

SOURCE = Path(__file__).with_name("kernel.c")
LIBRARY = Path(__file__).with_name(library_name())
"""The built kernel: beside this module, where the package build put it (and nowhere else)."""
SWITCH = "SPECTRAL_RIG_KERNEL"
"""Environment variable: ``off`` (or ``0``) traces through embreex and numpy instead."""
EMBREE_MAJOR = 4

_lock = threading.Lock()
_loaded: dict = {}


class KernelError(RuntimeError):
    """The kernel could not be loaded or bound (the tracer then uses embreex alone)."""


def embree_library() -> Path:
    """The Embree 4 shared library inside the installed embreex wheel (auditwheel puts it in
    ``embreex.libs``, delocate in ``embreex/.dylibs``)."""
    import embreex

    package = Path(embreex.__file__).resolve().parent
    pattern = "libembree4*.dylib" if sys.platform == "darwin" else "libembree4*.so*"
    found = [path for folder in (package.parent / "embreex.libs", package / ".dylibs", package)
             for path in sorted(folder.glob(pattern))]
    if not found:
        raise KernelError(f"no libembree4 beside embreex in {package.parent}")
    return found[0]


class Kernel:
    """The bound kernel: scenes and their queries, and the binding of the sparse product
    (:mod:`sim.render.sparse`), on numpy arrays."""

    def __init__(self, path: Path, library: Path):
        lib = ctypes.CDLL(str(path))
        p, n, i32 = ctypes.c_void_p, ctypes.c_long, ctypes.c_int32
        lib.rig_bind.argtypes = [ctypes.c_char_p]
        lib.rig_version.restype = ctypes.c_long
        lib.rig_scene_new.argtypes = [p, n]
        lib.rig_scene_new.restype = p
        lib.rig_scene_release.argtypes = [p]
        lib.rig_intersect.argtypes = [p, n, p, p, p, p, p, p, p, p]
        lib.rig_occluded.argtypes = [p, n, p, p, p, p]
        lib.rig_gather.argtypes = [p, n, n, p, ctypes.c_int, p, p, p, p, i32, p]
        lib.rig_csr_dense.argtypes = [n, p, p, p, p, n, p]
        lib.rig_direct_quad.argtypes = [p, n, n, p, p, ctypes.c_double, p, p, p, p, p, p]
        status = lib.rig_bind(str(library).encode())
        if status != 0:
            raise KernelError(f"{library}: {'does not open' if status == -1 else 'lacks a symbol'}")
        version = lib.rig_version()
        if version // 10000 != EMBREE_MAJOR:
            raise KernelError(f"{library}: Embree {version}, expected {EMBREE_MAJOR}.x")
        self.lib = lib
        self.path = path
        self.embree_version = f"{version // 10000}.{version // 100 % 100}.{version % 100}"

    def scene(self, triangles: np.ndarray) -> int:
        tris = np.ascontiguousarray(triangles, np.float32)
        handle = self.lib.rig_scene_new(tris.ctypes.data, tris.shape[0])
        if not handle:
            raise KernelError(f"Embree refused a scene of {tris.shape[0]} triangles")
        return handle

    def release(self, handle: int) -> None:
        self.lib.rig_scene_release(handle)

    def intersect(self, handle, o, d, tmax, prim, t, u, v, ng) -> None:
        self.lib.rig_intersect(handle, o.shape[0], o.ctypes.data, d.ctypes.data,
                               None if tmax is None else tmax.ctypes.data, prim.ctypes.data,
                               t.ctypes.data, u.ctypes.data, v.ctypes.data,
                               None if ng is None else ng.ctypes.data)

    def occluded(self, handle, o, d, tmax, out) -> None:
        self.lib.rig_occluded(handle, o.shape[0], o.ctypes.data, d.ctypes.data,
                              tmax.ctypes.data, out.ctypes.data)

    def gather(self, handle, origins, per_ray: bool, frames, local, pick, patch_of, miss,
               out) -> None:
        n, rays = out.shape
        self.lib.rig_gather(handle, n, rays, origins.ctypes.data, int(per_ray),
                            frames.ctypes.data, local.ctypes.data,
                            None if pick is None else pick.ctypes.data, patch_of.ctypes.data,
                            int(miss), out.ctypes.data)

    def direct_quad(self, handle, points, normals, eps, corners, light_normal, targets,
                    jacobian, estimate, state) -> None:
        n, k = targets.shape[:2]
        self.lib.rig_direct_quad(handle, n, k, points.ctypes.data, normals.ctypes.data, eps,
                                 corners.ctypes.data, light_normal.ctypes.data,
                                 targets.ctypes.data, jacobian.ctypes.data,
                                 estimate.ctypes.data, state.ctypes.data)

    def csr_dense(self, indptr, indices, data, X, out) -> None:
        self.lib.rig_csr_dense(out.shape[0], indptr.ctypes.data, indices.ctypes.data,
                               data.ctypes.data, X.ctypes.data, X.shape[1], out.ctypes.data)


def load_kernel() -> Kernel | None:
    """The kernel, checked and bound once per process; ``None`` where it is switched off,
    was not built, or fails a check or its binding (:func:`kernel_status` says why)."""
    if _switched_off():
        return None
    with _lock:
        if "kernel" not in _loaded:
            try:
                verify(LIBRARY, SOURCE)
                _loaded["kernel"] = Kernel(LIBRARY, embree_library())
                _loaded["why"] = None
            except Exception as error:  # noqa: BLE001 - any failure leaves embreex, with why
                _loaded["kernel"] = None
                _loaded["why"] = f"{type(error).__name__}: {error}" \
                    if not isinstance(error, (KernelError, RuntimeError)) else str(error)
        return _loaded["kernel"]


def _switched_off() -> bool:
    return os.environ.get(SWITCH, "").strip().lower() in ("off", "0", "no", "false")


def kernel_status() -> str:
    """One line: which path the tracer takes, and why."""
    kernel = load_kernel()
    if kernel is not None:
        return f"compiled kernel on Embree {kernel.embree_version} ({kernel.path})"
    if _switched_off():
        return f"embreex and numpy ({SWITCH} is off)"
    return f"embreex and numpy (no kernel: {_loaded.get('why')})"
