"""The OBJ reader (rig/config/obj_reader.py) on texts written here: fields, relative indices
as the format defines them, the corner forms, triangulation of any polygon (concave ones by
their area, against the shoelace formula), and each mistake as a line-numbered error."""

from __future__ import annotations

import numpy as np
import pytest

from rig.config.obj_reader import ObjError, read_obj

SQUARE = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"


def areas(mesh) -> np.ndarray:
    t = mesh.vertices[mesh.faces]
    return np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1) / 2


def normals(mesh) -> np.ndarray:
    t = mesh.vertices[mesh.faces]
    return np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])


def obj_of(points, *faces) -> str:
    rows = np.asarray(points, float).tolist()
    return "".join(f"v {x!r} {y!r} {z!r}\n" for x, y, z in rows) + \
        "".join("f " + " ".join(map(str, f)) + "\n" for f in faces)


# -- fields and lines ----------------------------------------------------------------------

def test_any_whitespace_crlf_comments_and_continuations_read_alike():
    plain = read_obj(SQUARE + "f 1 2 3 4\n")
    odd = read_obj("# header\r\nv\t0\t0\t0\r\n  v  1 \t 0 0   # a trailing comment\r\n"
                   "v 1 \\\r\n 1 0\r\nv 0 1 0\r\n\r\nf 1 2 \\\n3 4\r\n")
    np.testing.assert_array_equal(odd.vertices, plain.vertices)
    np.testing.assert_array_equal(odd.faces, plain.faces)
    assert odd.faces.tolist() == [[0, 1, 2], [0, 2, 3]]  # a convex polygon: the fan from 0


def test_a_byte_order_mark_and_a_w_coordinate_are_set_aside():
    mesh = read_obj("\ufeffv 0 0 0 1\nv 1 0 0 1\nv 0 1 0 0.5 0.5 0.5\nf 1 2 3\n")
    assert mesh.vertices.shape == (3, 3) and mesh.faces.tolist() == [[0, 1, 2]]
    assert mesh.skipped == ()


# -- indices ---------------------------------------------------------------------------------

def test_relative_indices_count_what_was_read_so_far_each_kind_on_its_own():
    # two quads, each written v v v v then f -4 -3 -2 -1, with vt and vn between them
    # counted apart: -1 of a vertex is the last v, of a normal the last vn
    text = ("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nvt 0 0\nvt 1 0\n"
            "f -4/-2/-1 -3/-1/-1 -2/-1/-1 -1/-2/-1\n"
            "v 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nvn 0 0 1\n"
            "f -4//-1 -3//-1 -2//-2 -1//-1\n")
    mesh = read_obj(text)
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]]


def test_the_four_corner_forms_name_the_same_vertices():
    head = SQUARE + "vt 0 0\nvn 0 0 1\n"
    forms = ["f 1 2 3 4", "f 1/1 2/1 3/1 4/1", "f 1//1 2//1 3//1 4//1",
             "f 1/1/1 2/1/1 3/1/1 4/1/1"]
    assert {str(read_obj(head + f + "\n").faces.tolist()) for f in forms} == \
        {"[[0, 1, 2], [0, 2, 3]]"}


def test_a_positive_index_may_point_forward_and_a_closing_repeat_is_dropped():
    mesh = read_obj("f 1 2 3 4 1\n" + SQUARE)
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]


@pytest.mark.parametrize("text, line, problem", [
    (SQUARE + "f 1 2 5\n", 5, "'f': vertex index 5 is out of range: the file has 4 vertices"),
    (SQUARE + "f -5 -3 -2\n", 5, "'f': vertex index -5 is out of range: 4 vertices read so far "
                                 "(relative indices -1..-4)"),
    ("f -1 -2 -3\n" + SQUARE, 1, "'f': vertex index -1 is out of range: no vertex read so far"),
    (SQUARE + "f 0 1 2\n", 5, "'f': vertex index 0: OBJ indices start at 1 (or -1 for the last "
                              "vertex read)"),
    (SQUARE + "vt 0 0\nf 1/2 2/1 3/1\n", 6, "'f': texture coordinate index 2 is out of range: "
                                            "the file has 1 texture coordinates"),
    (SQUARE + "f 1//-1 2//-1 3//-1\n", 5, "'f': normal index -1 is out of range: no normal "
                                          "read so far"),
    (SQUARE + "f 1 2\n", 5, "'f' needs at least 3 corners (v, v/vt, v//vn or v/vt/vn), got 2"),
    (SQUARE + "f 1/1/1/1 2 3\n", 5, "'f': expected a corner v, v/vt, v//vn or v/vt/vn, got "
                                    "'1/1/1/1'"),
    (SQUARE + "f 1 2 3.0\n", 5, "'f': expected a vertex index (an integer such as 3 or -1), "
                                "got '3.0'"),
    ("v 0 0 0\nv 1,5 0 0\n", 2, "'v': expected a number, got '1,5' (a decimal comma? OBJ "
                                "numbers use a point)"),
    ("v 0 0 0\nv 1 0 0 \\\n\nv 1_0 0 0\n", 4, "'v': expected a number, got '1_0'"),
    ("v 0 0\n", 1, "'v' needs 3 to 7 numbers (x y z, and w or a colour), got 2"),
    ("vn 0 0\n", 1, "'vn' needs 3 numbers (x y z), got 2"),
    ("usemtl\n", 1, "'usemtl' needs a material name"),
])
def test_each_mistake_names_its_line_and_what_was_expected(text, line, problem):
    with pytest.raises(ObjError) as caught:
        read_obj(text)
    assert (caught.value.line, caught.value.problem) == (line, problem)
    assert str(caught.value) == f"line {line}: {problem}"


def test_a_continued_line_is_numbered_by_its_first():
    with pytest.raises(ObjError) as caught:
        read_obj("v 0 0 0\nv 1 \\\n x 0\n")
    assert caught.value.line == 2


# -- materials and statements ---------------------------------------------------------------

def test_usemtl_holds_across_groups_and_objects_names_may_hold_spaces():
    text = (SQUARE + "f 1 2 3\nmtllib a b.mtl\nusemtl Oak Veneer\no top\nf 1 3 4\ng legs\n"
            "f 2 3 4\nusemtl Steel\ns 1\nf 1 2 4\nusemtl Oak Veneer\nf 4 3 2\n")
    mesh = read_obj(text)
    assert mesh.materials == (None, "Oak Veneer", "Steel")
    assert mesh.group.tolist() == [0, 1, 1, 2, 1]
    assert mesh.mtllibs == ("a b.mtl",)


def test_lines_points_and_groups_are_read_past_free_form_is_counted():
    mesh = read_obj(SQUARE + "l 1 2\np 3\ncstype bezier\ncurv 0 1 1 2\ncurv 0 1 2 3\n"
                             "f 1 2 3\nbogus 1\n")
    assert mesh.faces.tolist() == [[0, 1, 2]]
    assert mesh.skipped == (("cstype", 1, 7), ("curv", 2, 8), ("bogus", 1, 11))


# -- triangulation ----------------------------------------------------------------------------

L_SHAPE = [(3, 0), (3, 1), (1, 1), (1, 2), (0, 2), (0, 0)]
"""An L of area 3 x 1 + 1 x 1 = 4, starting at a corner whose fan would leave it: the fan
from (3, 0) has a triangle over the notch at (1, 1)."""


@pytest.mark.parametrize("tilt", [0.0, 0.7])
def test_a_concave_l_triangulates_to_its_area_all_facing_one_way(tilt):
    c, s = np.cos(tilt), np.sin(tilt)
    points = [(x, y * c, y * s + 5.0) for x, y in L_SHAPE]  # any plane, not only z = const
    mesh = read_obj(obj_of(points, range(1, 7)))
    assert mesh.faces.shape == (4, 3)
    assert areas(mesh).sum() == pytest.approx(4.0, rel=1e-12)
    up = np.array([0.0, -s, c])  # the L runs counter-clockwise about it
    assert (normals(mesh) @ up > 0).all()
    assert mesh.not_planar == () and mesh.self_intersecting == ()
    # the fan from the first corner is what a reader that does not clip ears gives: wrong
    fan = np.array([[0, i, i + 1] for i in range(1, 5)])
    t = np.asarray(points)[fan]
    assert not (np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]) @ up > 0).all()


def test_concave_quads_split_along_their_inside_diagonal():
    # a dart: its corner 1 is reflex, so the fan's diagonal 0-2 lies outside it
    dart = [(0, 0, 0), (1, 0.3, 0), (2, 0, 0), (1, 2, 0)]
    mesh = read_obj(obj_of(dart, [1, 2, 3, 4]))
    shoelace = 0.5 * abs(sum(x0 * y1 - x1 * y0 for (x0, y0, _), (x1, y1, _)
                             in zip(dart, dart[1:] + dart[:1], strict=True)))
    assert areas(mesh).sum() == pytest.approx(shoelace, rel=1e-12)
    assert mesh.faces.tolist() == [[1, 2, 3], [0, 1, 3]]
    assert (normals(mesh)[:, 2] > 0).all()


def test_star_polygons_of_any_size_keep_area_and_winding():
    rng = np.random.default_rng(24)
    for n in range(4, 16):
        angle = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 0.3, n)
        r = rng.uniform(0.2, 1.0, n)
        x, y = r * np.cos(angle), r * np.sin(angle)  # star-shaped about 0: simple
        shoelace = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
        rotation = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        points = np.stack([x, y, np.zeros(n)], axis=1) @ rotation.T + [1.0, -2.0, 0.5]
        mesh = read_obj(obj_of(points, range(1, n + 1)))
        assert mesh.faces.shape == (n - 2, 3)
        assert areas(mesh).sum() == pytest.approx(shoelace, rel=1e-9), n
        assert (normals(mesh) @ rotation[:, 2] > 0).all(), n


@pytest.mark.parametrize("n", [5, 6, 12, 64])
def test_a_convex_polygon_is_the_fan_from_its_first_corner(n):
    angle = np.arange(n) * 2 * np.pi / n
    mesh = read_obj(obj_of(np.stack([np.cos(angle), np.sin(angle), np.ones(n)], axis=1),
                           range(1, n + 1)))
    assert mesh.faces.tolist() == [[0, i, i + 1] for i in range(1, n - 1)]
    assert areas(mesh).sum() == pytest.approx(n / 2 * np.sin(2 * np.pi / n), rel=1e-12)


def test_a_non_planar_or_crossed_polygon_is_reported_with_its_line():
    twisted = obj_of([(0, 0, 0), (1, 0, 0), (1, 1, 0.2), (0, 1, 0)], [1, 2, 3, 4])
    mesh = read_obj(twisted)
    assert mesh.not_planar == (5,) and mesh.faces.shape == (2, 3)
    assert mesh.largest_departure == pytest.approx(0.05 / np.sqrt(1.02 * 2.04), rel=1e-9)
    bowtie = obj_of([(0, 0, 0), (1, 1, 0), (1, 0, 0), (0, 1, 0)], [1, 2, 3, 4])
    assert read_obj(bowtie).self_intersecting == (5,)
    pentagram = [(np.cos(a), np.sin(a), 0.0) for a in np.arange(5) * 4 * np.pi / 5]
    mesh = read_obj(SQUARE + "f 1 2 3\n" + obj_of(pentagram, [-5, -4, -3, -2, -1]))
    assert mesh.self_intersecting == (11,) and mesh.faces.shape == (4, 3)
    assert read_obj(obj_of([(0, 0, 0), (1, 0, 0), (1, 1, 1e-6), (0, 1, 0)],
                           [1, 2, 3, 4])).not_planar == ()  # rounding, not a twist


def test_a_repeated_corner_is_one_corner_a_collapsed_face_is_a_degenerate_triangle():
    mesh = read_obj(SQUARE + "f 1 2 3 3\nf 1 1 2\n")
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 1, 1]]
