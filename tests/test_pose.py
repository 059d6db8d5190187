"""7D projection of triangle grasps, against hand-computed planes and intrinsics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgdn.geometry import TriangleGrasp
from sgdn.pose import grasp_to_pose, rotation_to_quaternion

FX = FY = 500.0
CX, CY = 80.0, 60.0
INTR = (FX, FY, CX, CY)
H, W = 120, 160


def plane_depth(slope_x=0.0, distance=1.0):
    """z-depth of the plane z = distance + slope_x * X seen through every pixel."""
    rows, cols = np.mgrid[0:H, 0:W]
    a = (cols - CX) / FX
    return (distance / (1.0 - slope_x * a)).astype(np.float32)


def test_fronto_parallel_plane():
    grasp = TriangleGrasp(CX + 50, CY, theta=0.0, width=100.0)
    pose = grasp_to_pose(grasp, plane_depth(), INTR)
    np.testing.assert_allclose(pose.position, [0.1, 0.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(pose.approach, [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(pose.closing, [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(pose.rotation[:, 1], [0, 1, 0], atol=1e-6)
    assert pose.opening == pytest.approx(0.2)
    assert (pose.depth_source, pose.normal_source, pose.frame) == ("pixel", "surface", "camera")
    np.testing.assert_allclose(pose.rotation @ pose.rotation.T, np.eye(3), atol=1e-9)
    assert np.linalg.det(pose.rotation) == pytest.approx(1.0)


def test_theta_up_on_screen_closes_towards_minus_y():
    pose = grasp_to_pose(TriangleGrasp(CX, CY, math.pi / 2, 50.0), plane_depth(distance=2.0), INTR)
    np.testing.assert_allclose(pose.closing, [0, -1, 0], atol=1e-6)
    assert pose.opening == pytest.approx(50 * 2.0 / FY)


def test_tilted_plane_normal_and_closing_axis():
    # plane z = 1 + 0.5 X: normal towards the camera (0.5, 0, -1)/|.|, approach the opposite
    pose = grasp_to_pose(TriangleGrasp(CX, CY, 0.0, 40.0), plane_depth(slope_x=0.5), INTR)
    np.testing.assert_allclose(pose.position, [0, 0, 1], atol=1e-6)
    np.testing.assert_allclose(pose.approach, np.array([-0.5, 0, 1]) / math.sqrt(1.25), atol=1e-4)
    np.testing.assert_allclose(pose.closing, np.array([1, 0, 0.5]) / math.sqrt(1.25), atol=1e-4)
    assert pose.normal_source == "surface"


def test_top_down_uses_table_normal_and_world_frame():
    depth = plane_depth(slope_x=0.5)
    cam = grasp_to_pose(TriangleGrasp(CX, CY, 0.0, 40.0), depth, INTR, top_down=True)
    np.testing.assert_allclose(cam.approach, [0, 0, 1], atol=1e-9)
    assert cam.normal_source == "table"
    # camera 1 m above the table looking down: camera x = world x, y = -world y, z = -world z
    camera_to_world = np.eye(4)
    camera_to_world[:3, :3] = np.diag([1.0, -1.0, -1.0])
    camera_to_world[:3, 3] = [0, 0, 1.0]
    grasp = TriangleGrasp(CX + 50, CY, math.pi / 2, 40.0)
    pose = grasp_to_pose(grasp, plane_depth(), INTR, camera_to_world=camera_to_world, top_down=True)
    assert pose.frame == "world"
    np.testing.assert_allclose(pose.position, [0.1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(pose.approach, [0, 0, -1], atol=1e-9)
    np.testing.assert_allclose(pose.closing, [0, 1, 0], atol=1e-6)  # up on screen = +y world


def test_missing_depth_uses_neighbourhood_then_fails_clearly():
    depth = plane_depth()
    depth[CY_INT := int(CY), int(CX)] = 0.0
    pose = grasp_to_pose(TriangleGrasp(CX, CY, 0.0, 40.0), depth, INTR)
    assert pose.depth_source == "neighbourhood"
    assert pose.depth == pytest.approx(1.0)
    depth[CY_INT - 8 : CY_INT + 9, int(CX) - 8 : int(CX) + 9] = np.nan
    with pytest.raises(ValueError, match="no valid depth"):
        grasp_to_pose(TriangleGrasp(CX, CY, 0.0, 40.0), depth, INTR, search_radius=5)


def test_range_depth_is_converted_to_z():
    rows, cols = np.mgrid[0:H, 0:W]
    ray_norm = np.sqrt(((cols - CX) / FX) ** 2 + ((rows - CY) / FY) ** 2 + 1.0)
    pose = grasp_to_pose(
        TriangleGrasp(CX + 50, CY + 20, 0.0, 40.0), 1.5 * ray_norm, INTR, depth_is_range=True
    )
    np.testing.assert_allclose(pose.position, [0.15, 0.06, 1.5], atol=1e-6)


def test_quaternion_and_bad_inputs():
    np.testing.assert_allclose(rotation_to_quaternion(np.eye(3)), [0, 0, 0, 1])
    half = math.sqrt(0.5)
    np.testing.assert_allclose(
        rotation_to_quaternion(np.diag([1.0, -1.0, -1.0])), [1, 0, 0, 0], atol=1e-12
    )
    rz90 = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    np.testing.assert_allclose(rotation_to_quaternion(rz90), [0, 0, half, half])
    with pytest.raises(ValueError, match="intrinsics"):
        grasp_to_pose(TriangleGrasp(1, 1, 0, 1), plane_depth(), (1.0, 2.0))
    with pytest.raises(ValueError, match=r"\[H, W\]"):
        grasp_to_pose(TriangleGrasp(1, 1, 0, 1), np.zeros((2, 2, 2)), INTR)
    d = grasp_to_pose(TriangleGrasp(CX, CY, 0.3, 10), plane_depth(), INTR).as_dict()
    assert set(d) >= {"position", "quaternion_xyzw", "opening", "depth_source", "frame"}


def test_base_in_metres_and_the_gripper_size_wins_with_depth():
    from sgdn.gripper import Gripper

    grasp = TriangleGrasp(CX, CY, theta=0.0, width=100.0, base=40.0)
    depth = plane_depth(distance=0.5)  # 1 px = 0.5 / 500 = 1 mm
    pose = grasp_to_pose(grasp, depth, INTR)
    assert pose.base == pytest.approx(0.040) and pose.grasp.base == 40.0
    # a 30 mm base at 1 mm per pixel is 30 px, whatever the model's pixels said
    sized = grasp_to_pose(grasp, depth, INTR, gripper=Gripper(base_m=0.03, stroke_m=None))
    assert sized.grasp.base == pytest.approx(30.0) and sized.base == pytest.approx(0.03)
    assert sized.opening == pytest.approx(0.1)
    with pytest.raises(ValueError, match="more than the gripper's stroke 0.0800 m"):
        grasp_to_pose(grasp, depth, INTR, gripper=Gripper(0.03, stroke_m=0.08))
    with pytest.raises(ValueError, match="gripper.base_m"):
        Gripper(base_m=-0.01)
