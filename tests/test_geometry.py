"""Grasp geometry: hand-computed vertices, conversions and their round trips."""

import math

import numpy as np
import pytest

from sgdn.geometry import (
    GraspRectangle,
    TriangleGrasp,
    angle_difference,
    normalize_angle,
    normalize_symmetric_angle,
    rectangle_corners_array,
)


def test_theta_is_normalised_into_zero_two_pi():
    assert TriangleGrasp(0, 0, -math.pi / 2, 10).theta == pytest.approx(3 * math.pi / 2)
    assert TriangleGrasp(0, 0, 5 * math.pi, 10).theta == pytest.approx(math.pi)
    assert TriangleGrasp(0, 0, 2 * math.pi, 10).theta == 0.0
    assert 0.0 <= normalize_angle(-1e-18) < 2 * math.pi


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_non_finite_values_are_rejected(bad):
    with pytest.raises(ValueError, match="finite"):
        TriangleGrasp(bad, 0, 0, 10)
    with pytest.raises(ValueError, match="finite"):
        TriangleGrasp(0, 0, bad, 10)


def test_negative_width_is_rejected():
    with pytest.raises(ValueError, match="width"):
        TriangleGrasp(0, 0, 0, -1)


def test_vertices_theta_zero_points_right():
    g = TriangleGrasp(100, 50, 0.0, 60, base=40)
    np.testing.assert_allclose(g.apex, [130, 50])
    np.testing.assert_allclose(g.base_midpoint, [70, 50])
    np.testing.assert_allclose(sorted(g.base_corners[:, 1]), [30, 70])
    np.testing.assert_allclose(g.base_corners[:, 0], [70, 70])
    assert g.polygon().area == pytest.approx(0.5 * 40 * 60)


def test_theta_ninety_degrees_points_up_on_screen():
    # y points down, so counter-clockwise on screen by 90 deg is towards smaller rows
    g = TriangleGrasp(10, 10, math.pi / 2, 8)
    np.testing.assert_allclose(g.apex, [10, 6], atol=1e-12)
    np.testing.assert_allclose(g.base_midpoint, [10, 14], atol=1e-12)


def test_flipped_swaps_apex_and_base():
    g = TriangleGrasp(10, 20, 0.3, 30)
    f = g.flipped()
    np.testing.assert_allclose(f.apex, g.base_midpoint)
    assert f.theta == pytest.approx(0.3 + math.pi)


def test_triangle_rectangle_round_trip():
    g = TriangleGrasp(12.5, 7.0, 4.0, 33.0, base=40.0, score=0.7)
    r = g.to_rectangle()
    assert (r.x, r.y, r.angle, r.opening, r.jaw) == pytest.approx((12.5, 7.0, 4.0, 33.0, 40.0))
    assert g.to_rectangle(jaw=g.width / 2).jaw == pytest.approx(16.5)
    back = r.to_triangle(score=0.7)
    assert back == g


def test_cornell_corners_hand_computed():
    # opening along +x (length 40), jaw along y (length 20), centre (120, 60)
    corners = np.array([[100, 50], [140, 50], [140, 70], [100, 70]], float)
    r = GraspRectangle.from_cornell_corners(corners)
    assert (r.x, r.y, r.angle, r.opening, r.jaw) == pytest.approx((120, 60, 0, 40, 20))
    # vertex 0 -> 1 going up the screen (dy < 0) is +90 deg, wrapped to -90 (same rectangle)
    up = np.array([[0, 40], [0, 0], [10, 0], [10, 40]], float)
    assert GraspRectangle.from_cornell_corners(up).angle == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize("angle", [-1.5, -0.7, 0.0, 0.4, 1.2])
def test_cornell_round_trip(angle):
    r = GraspRectangle(200.0, 150.0, angle, 55.0, 18.0)
    back = GraspRectangle.from_cornell_corners(r.to_cornell_corners())
    np.testing.assert_allclose(back.as_array(), r.as_array(), atol=1e-9)


def test_cornell_rejects_nan_and_bad_shape():
    with pytest.raises(ValueError, match="NaN"):
        GraspRectangle.from_cornell_corners([[0, 0], [1, 0], [1, float("nan")], [0, 1]])
    with pytest.raises(ValueError, match="4"):
        GraspRectangle.from_cornell_corners([[0, 0], [1, 0], [1, 1]])


def test_jacquard_angle_is_mirrored():
    # 30 degrees clockwise on screen in Jacquard = -30 degrees counter-clockwise here
    r = GraspRectangle.from_jacquard(10, 20, 30.0, 50, 15)
    assert r.angle == pytest.approx(-math.radians(30))
    corners = r.corners()
    dx, dy = corners[1] - corners[0]
    assert dy > 0  # clockwise on screen means moving down the image while going right
    assert r.to_jacquard() == pytest.approx((10, 20, 30.0, 50, 15))


def test_angle_difference_modes():
    d = math.radians
    assert angle_difference(d(5), d(355), "directional") == pytest.approx(d(10))
    assert angle_difference(d(5), d(185), "directional") == pytest.approx(d(180))
    assert angle_difference(d(5), d(185), "symmetric") == pytest.approx(0, abs=1e-12)
    assert angle_difference(d(89), d(-89), "symmetric") == pytest.approx(d(2))
    np.testing.assert_allclose(
        angle_difference(0.0, np.array([0.1, -0.1]), "symmetric"), [0.1, 0.1]
    )
    with pytest.raises(ValueError, match="angle mode"):
        angle_difference(0, 0, "bogus")


def test_symmetric_normalisation_range():
    for a in np.linspace(-10, 10, 101):
        w = normalize_symmetric_angle(a)
        assert -math.pi / 2 <= w < math.pi / 2
        assert angle_difference(w, a, "symmetric") == pytest.approx(0, abs=1e-9)


def test_vectorised_corners_match_scalar():
    rects = np.array([[10, 20, 0.3, 40, 10], [0, 0, -2.0, 5, 7]], float)
    np.testing.assert_allclose(
        rectangle_corners_array(rects)[1], GraspRectangle(*rects[1]).corners()
    )
    assert GraspRectangle(*rects[0]).polygon().area == pytest.approx(400)


def test_dict_round_trip():
    g = TriangleGrasp(1, 2, 3, 4, score=0.5)
    assert TriangleGrasp.from_dict(g.as_dict()) == g
    with pytest.raises(ValueError, match="theta"):
        TriangleGrasp.from_dict({"x": 1, "y": 2, "width": 3})
