"""Shapes as triangles: box (seen from inside), cube, quad, sphere, triangle meshes.

Each function returns a :class:`~sim.render.scene.Surface` whose triangle
normals ``(v1 - v0) x (v2 - v0)`` point to the side that is lit: into the
room for a box and an ``inside`` sphere, out of the solid for a cube, a
sphere and a closed mesh. Those are one-sided; a quad and an open mesh are
two-sided. Axes: y is up; a box's faces are ``left`` (x = min), ``right``
(x = max), ``floor`` (y = min), ``ceiling`` (y = max), ``back`` (z = min) and
``front`` (z = max).
"""

from __future__ import annotations

import numpy as np

from sim.errors import SceneError
from sim.render.scene import Surface

BOX_FACES = ("left", "right", "floor", "ceiling", "back", "front")


def _quad_triangles(c: np.ndarray) -> np.ndarray:
    return np.stack([c[[0, 1, 2]], c[[0, 2, 3]]])


def box(name: str, min_m, max_m, material: int, faces: dict | None = None) -> Surface:
    """An axis-aligned box seen from inside.

    ``faces`` maps a face name of :data:`BOX_FACES` to a material index, or to
    ``None`` for no face there; unnamed faces take ``material``.
    """
    lo, hi = np.asarray(min_m, dtype=np.float64), np.asarray(max_m, dtype=np.float64)
    if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
        raise SceneError(f"box {name!r}: expected min < max in x, y and z, got {min_m}, {max_m}")
    faces = dict(faces or {})
    unknown = set(faces) - set(BOX_FACES)
    if unknown:
        raise SceneError(f"box {name!r}: face {sorted(unknown)[0]!r}; allowed are "
                         f"{', '.join(BOX_FACES)}")
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    quads = {
        "left": [[x0, y0, z0], [x0, y0, z1], [x0, y1, z1], [x0, y1, z0]],
        "right": [[x1, y0, z0], [x1, y1, z0], [x1, y1, z1], [x1, y0, z1]],
        "floor": [[x0, y0, z0], [x1, y0, z0], [x1, y0, z1], [x0, y0, z1]],
        "ceiling": [[x0, y1, z0], [x0, y1, z1], [x1, y1, z1], [x1, y1, z0]],
        "back": [[x0, y0, z0], [x0, y1, z0], [x1, y1, z0], [x1, y0, z0]],
        "front": [[x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]],
    }
    triangles, materials = [], []
    for face in BOX_FACES:
        m = faces.get(face, material)
        if m is None:
            continue
        tris = _quad_triangles(np.asarray(quads[face], dtype=np.float64))
        normal = np.cross(tris[0, 1] - tris[0, 0], tris[0, 2] - tris[0, 0])
        if normal @ ((lo + hi) / 2 - tris[0].mean(axis=0)) < 0:
            tris = tris[:, ::-1]  # wound to face into the box
        triangles.append(tris)
        materials += [m, m]
    if not triangles:
        raise SceneError(f"box {name!r}: every face is 'none'; nothing is left")
    return Surface(name, np.concatenate(triangles), np.asarray(materials), one_sided=True)


def rotation_matrix(rotate_x_deg=0.0, rotate_y_deg=0.0, rotate_z_deg=0.0) -> np.ndarray:
    """(3, 3) rotation about x, then y, then z (right-handed, degrees)."""
    ax, ay, az = np.radians([rotate_x_deg, rotate_y_deg, rotate_z_deg])
    rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    return rz @ ry @ rx


def cube(name: str, center, size: float, material: int, rotate_y_deg: float = 0.0) -> Surface:
    """A closed cube of edge ``size`` m, rotated about the vertical axis through its centre."""
    if not (np.isfinite(size) and size > 0):
        raise SceneError(f"cube {name!r}: size {size!r}; expected a length > 0")
    outside_in = box(name, [-0.5] * 3, [0.5] * 3, material).triangles
    unit = outside_in[:, ::-1]  # reversed winding: normals point out
    rotated = unit * size @ rotation_matrix(rotate_y_deg=rotate_y_deg).T
    return Surface(name, rotated + np.asarray(center, dtype=np.float64), material,
                   one_sided=True)


def quad(name: str, corners, material: int) -> Surface:
    """A planar quad (4, 3) as two triangles, two-sided."""
    c = np.asarray(corners, dtype=np.float64)
    if c.shape != (4, 3):
        raise SceneError(f"quad {name!r}: corners of shape {c.shape}, expected (4, 3)")
    return Surface(name, _quad_triangles(c), material, one_sided=False)


def icosphere(subdivisions: int) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere: vertices (V, 3) and faces (F, 3) with outward winding, F = 20 * 4**n."""
    t = (1.0 + 5.0**0.5) / 2.0
    vertices = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                         [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
                        dtype=np.float64)
    faces = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                      [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                      [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                      [8, 6, 7], [9, 8, 1]])
    vertices /= np.linalg.norm(vertices, axis=1, keepdims=True)
    for _ in range(subdivisions):
        edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
        edges.sort(axis=1)
        unique, inverse = np.unique(edges, axis=0, return_inverse=True)
        mid = vertices[unique].mean(axis=1)
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = inverse.reshape(3, -1) + len(vertices)
        a, b, c = faces.T
        ab, bc, ca = m
        faces = np.concatenate([np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1),
                                np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)])
        vertices = np.concatenate([vertices, mid])
    return vertices, faces


def sphere(name: str, center, radius: float, material: int, subdivisions: int = 3,
           inside: bool = False) -> Surface:
    """An icosphere of ``radius`` m; ``inside = True`` makes it an enclosure lit from within."""
    if not (np.isfinite(radius) and radius > 0):
        raise SceneError(f"sphere {name!r}: radius {radius!r}; expected a length > 0")
    if int(subdivisions) != subdivisions or not 0 <= subdivisions <= 7:
        raise SceneError(f"sphere {name!r}: subdivisions {subdivisions!r}; expected 0..7")
    vertices, faces = icosphere(int(subdivisions))
    triangles = vertices[faces] * radius + np.asarray(center, dtype=np.float64)
    if inside:
        triangles = triangles[:, ::-1]
    return Surface(name, triangles, material, one_sided=True)


def is_closed(faces: np.ndarray) -> bool:
    """Whether every edge is shared by exactly two faces with opposite directions.

    Each directed edge (a, b) is the integer a V + b: the edges are closed when those are
    distinct and, sorted, equal the reversed edges b V + a sorted (O(F log F), 1 s for 10^6
    faces, where a set of tuples took a minute).
    """
    faces = np.asarray(faces, dtype=np.int64)
    if faces.size == 0:
        return False
    a = faces.ravel()
    b = faces[:, [1, 2, 0]].ravel()
    count = int(faces.max()) + 1
    forward = np.sort(a * count + b)
    if np.any(forward[1:] == forward[:-1]):
        return False
    return bool(np.array_equal(forward, np.sort(b * count + a)))


def mesh(name: str, vertices, faces, material, *, translate=(0.0, 0.0, 0.0), scale=1.0,
         rotate_x_deg=0.0, rotate_y_deg=0.0, rotate_z_deg=0.0) -> Surface:
    """A triangle mesh: ``vertices`` (V, 3), ``faces`` (F, 3) indices; closed meshes are one-sided.

    The transform is scale, then rotation (x, y, z), then translation.
    ``material`` is one index or (F,) indices.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise SceneError(f"mesh {name!r}: expected vertices (V, 3) and triangle faces (F, 3), "
                         f"got {vertices.shape} and {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise SceneError(f"mesh {name!r}: a face refers to a vertex outside 0..{len(vertices) - 1}")
    scale = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
    if not np.all(np.isfinite(scale)) or np.any(scale == 0):
        raise SceneError(f"mesh {name!r}: scale {scale.tolist()}; expected non-zero numbers")
    R = rotation_matrix(rotate_x_deg, rotate_y_deg, rotate_z_deg)
    placed = (vertices * scale) @ R.T + np.asarray(translate, dtype=np.float64)
    triangles = placed[faces]
    if np.prod(np.sign(scale)) < 0:  # a mirroring scale turns the winding inside out
        triangles = triangles[:, ::-1]
    return Surface(name, triangles, material, one_sided=is_closed(faces))
