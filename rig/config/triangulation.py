"""Polygons of a mesh file into triangles: each in its best-fit plane (Newell's normal), a
convex one as the fan from its first corner, a concave one by ear clipping, so the
triangles cover the polygon and keep its winding; polygons that leave their plane or cross
themselves are triangulated all the same and reported. Vectorised over polygons of one
size; only concave or crossed polygons of 5 corners or more are clipped one by one.
"""

from __future__ import annotations

import numpy as np

PLANAR_TOLERANCE = 1e-4
"""A polygon is planar when no corner is further than this fraction of the polygon's size
(its longest diagonal) from its best-fit plane; CAD exports round to ~1e-7 of the model."""


def triangulate(vertices: np.ndarray, polygons: list[list[int]]):
    """Triangles of ``polygons`` (lists of indices into ``vertices`` (V, 3)).

    Returns (faces (F, 3) int, owner (F,) int: each triangle's polygon, not_planar and
    self_intersecting (P,) bool, the largest departure from planarity over polygon size).
    Triangles stay in polygon order; a polygon's triangles keep its winding, and a convex
    polygon is the fan from its first corner.
    """
    sizes = np.array([len(p) for p in polygons], dtype=np.int64)
    count = sizes - 2
    start = np.concatenate([[0], np.cumsum(count)[:-1]]) if len(polygons) else count
    faces = np.zeros((int(count.sum()), 3), dtype=np.int64)
    owner = np.repeat(np.arange(len(polygons)), count)
    not_planar = np.zeros(len(polygons), dtype=bool)
    crossing = np.zeros(len(polygons), dtype=bool)
    departure = 0.0
    for n in np.unique(sizes):
        which = np.flatnonzero(sizes == n)
        corners = np.array([polygons[k] for k in which], dtype=np.int64)
        if n == 3:
            faces[start[which]] = corners
            continue
        if n == 4:
            tris, flat, crossed, worst = _quads(vertices, corners)
            faces[start[which]], faces[start[which] + 1] = tris[:, 0], tris[:, 1]
        else:
            convex, flat, worst = _convex(vertices[corners])
            crossed = np.zeros(len(which), dtype=bool)
            fan_of = np.array([[0, i, i + 1] for i in range(1, n - 1)])
            faces[start[which[convex]][:, None] + np.arange(n - 2)] = \
                corners[convex][:, fan_of]
            for row in np.flatnonzero(~convex):
                k = which[row]
                local, flat[row], crossed[row], worst[row] = _polygon(vertices[corners[row]])
                faces[start[k]:start[k] + n - 2] = corners[row][local]
        not_planar[which], crossing[which] = ~flat, crossed
        departure = max(departure, float(worst.max(initial=0.0)))
    return faces, owner, not_planar, crossing, departure


def _quads(vertices: np.ndarray, corners: np.ndarray):
    """Quads (Q, 4) split along the diagonal that lies inside them: 0-2 (the fan) unless its
    two triangles face opposite ways (corner 1 or 3 is reflex), else 1-3.

    Returns (triangles (Q, 2, 3), planar (Q,), self-intersecting (Q,), departure (Q,)): a
    crossed (bow-tie) quad has no inside diagonal (both splits fold), and gets the fan."""
    p = vertices[corners]

    def normal(a, b, c):
        return np.cross(p[:, b] - p[:, a], p[:, c] - p[:, a])

    def agree(first, second):  # > 0: the two triangles face the same way
        return np.einsum("ij,ij->i", first, second)

    n012, n023, n123, n130 = normal(0, 1, 2), normal(0, 2, 3), normal(1, 2, 3), normal(1, 3, 0)
    fan, other = agree(n012, n023), agree(n123, n130)
    size2 = np.maximum(np.einsum("ij,ij->i", p[:, 2] - p[:, 0], p[:, 2] - p[:, 0]),
                       np.einsum("ij,ij->i", p[:, 3] - p[:, 1], p[:, 3] - p[:, 1]))
    tiny = 1e-24 * size2 ** 2  # a product of two doubled areas, negligible for the quad's size
    use_other = (fan <= tiny) & (other > tiny)
    c = corners
    triangles = np.where(use_other[:, None, None],
                         np.stack([c[:, [1, 2, 3]], c[:, [0, 1, 3]]], axis=1),
                         np.stack([c[:, [0, 1, 2]], c[:, [0, 2, 3]]], axis=1))
    crossed = (fan < -tiny) & (other < -tiny)
    newell = np.cross(p[:, 2] - p[:, 0], p[:, 3] - p[:, 1])  # Newell's normal, for 4 corners
    length = np.linalg.norm(newell, axis=1)
    unit = newell / np.where(length > 0, length, 1.0)[:, None]
    height = np.abs(np.einsum("ijk,ik->ij", p - p.mean(axis=1)[:, None], unit)).max(axis=1)
    worst = np.where((length > 0) & (size2 > 0), height / np.sqrt(np.where(size2 > 0, size2, 1)),
                     0.0)
    return triangles, worst <= PLANAR_TOLERANCE, crossed, worst


def _convex(points: np.ndarray):
    """Of polygons (P, n, 3): which are convex (each corner turns the same way about the
    Newell normal, the turns summing to one full turn: a pentagram turns twice), which are
    planar, and each one's departure from its plane over its size."""
    normal = np.cross(points, np.roll(points, -1, axis=1)).sum(axis=1)
    length = np.linalg.norm(normal, axis=1)
    unit = normal / np.where(length > 0, length, 1.0)[:, None]
    edge = np.roll(points, -1, axis=1) - points
    before = np.roll(edge, 1, axis=1)
    turn = np.arctan2(np.einsum("pij,pj->pi", np.cross(before, edge), unit),
                      np.einsum("pij,pij->pi", before, edge))
    convex = (length > 0) & (turn > 1e-9).all(axis=1) \
        & (np.abs(turn.sum(axis=1) - 2 * np.pi) < 1e-6)
    size = np.linalg.norm(points[:, :, None] - points[:, None], axis=3).max(axis=(1, 2))
    height = np.abs(np.einsum("pij,pj->pi", points - points.mean(axis=1)[:, None], unit)).max(
        axis=1)
    worst = np.where((length > 0) & (size > 0), height / np.where(size > 0, size, 1.0), 0.0)
    return convex, worst <= PLANAR_TOLERANCE, worst


def _polygon(points: np.ndarray):
    """One polygon's corners (n, 3) triangulated by ear clipping in its best-fit plane.

    Returns (triangles (n-2, 3) local indices, planar, self-intersecting, departure)."""
    n = len(points)
    normal = np.cross(points, np.roll(points, -1, axis=0)).sum(axis=0)  # Newell's
    length = float(np.linalg.norm(normal))
    centre = points.mean(axis=0)
    size = float(np.max(np.linalg.norm(points[:, None] - points[None], axis=2)))
    if length == 0.0 or size == 0.0:  # no area: the fan, whose triangles are degenerate
        return np.array([[0, i, i + 1] for i in range(1, n - 1)]), True, False, 0.0
    unit = normal / length
    worst = float(np.abs((points - centre) @ unit).max()) / size
    axis = np.eye(3)[int(np.argmin(np.abs(unit)))]
    u = np.cross(unit, axis)
    u /= np.linalg.norm(u)
    v = np.cross(unit, u)  # (u, v, normal) right-handed: the polygon runs counter-clockwise
    flat = np.stack([(points - centre) @ u, (points - centre) @ v], axis=1) / size
    return _ear_clip(flat), worst <= PLANAR_TOLERANCE, _crosses_itself(flat), worst


def _cross2(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) \
        - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


def _ear_clip(p: np.ndarray) -> np.ndarray:
    """Triangles (n-2, 3) of a counter-clockwise polygon ``p`` (n, 2), size ~1.

    An ear is a convex corner whose triangle holds no other remaining corner (on its edges
    counts as inside); each pass takes the first from the start, so a convex polygon is the
    fan from corner 0. Without an ear (a polygon that crosses itself) the most convex
    corner is cut, so every polygon still gives n-2 triangles."""
    eps = 1e-12
    remaining = list(range(len(p)))
    triangles = []
    while len(remaining) > 3:
        m = len(remaining)
        ring = np.array(remaining)
        prev, ear, nxt = ring, np.roll(ring, -1), np.roll(ring, -2)
        turn = _cross2(p[prev], p[ear], p[nxt])
        chosen = None
        for k in np.flatnonzero(turn > eps):
            a, b, c = p[prev[k]], p[ear[k]], p[nxt[k]]
            others = ring[(np.arange(m) != k) & (np.arange(m) != (k + 1) % m)
                          & (np.arange(m) != (k + 2) % m)]
            q = p[others]
            # a corner at the same place as one of the ear's (a bridge to a hole) is not in it
            q = q[~(np.all(q == a, axis=1) | np.all(q == b, axis=1) | np.all(q == c, axis=1))]
            inside = (_cross2(a, b, q) >= -eps) & (_cross2(b, c, q) >= -eps) \
                & (_cross2(c, a, q) >= -eps)
            if not inside.any():
                chosen = int(k)
                break
        if chosen is None:
            chosen = int(np.argmax(turn))
        triangles.append((prev[chosen], ear[chosen], nxt[chosen]))
        remaining.pop((chosen + 1) % m)
    triangles.append(tuple(remaining))
    return np.array(triangles, dtype=np.int64)


def _crosses_itself(p: np.ndarray) -> bool:
    """Whether two edges of the closed polygon ``p`` (n, 2) that share no corner cross."""
    n = len(p)
    a, b = p, np.roll(p, -1, axis=0)
    i, j = np.triu_indices(n, 2)
    keep = ~((i == 0) & (j == n - 1))
    i, j = i[keep], j[keep]
    eps = 1e-12
    d1, d2 = _cross2(a[i], b[i], a[j]), _cross2(a[i], b[i], b[j])
    d3, d4 = _cross2(a[j], b[j], a[i]), _cross2(a[j], b[j], b[i])
    apart_i = ((d1 > eps) & (d2 < -eps)) | ((d1 < -eps) & (d2 > eps))  # j's ends either side
    apart_j = ((d3 > eps) & (d4 < -eps)) | ((d3 < -eps) & (d4 > eps))
    return bool((apart_i & apart_j).any())
