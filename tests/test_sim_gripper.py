"""The simulated grippers: fingers where the triangle puts them, opening, force-limited
closing that stops at the object's faces, and one-directional grasps next to a notched wall."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgdn.geometry import TriangleGrasp
from sgdn.pose import GripperPose, grasp_to_pose
from sgdn.sim.gripper import SIDES, finger_layout, min_opening
from sgdn.sim.scene import SceneObject, assemble_scene, camera_to_world
from sgdn.sim.settings import GripperSettings, SimSettings
from sgdn.sim.trial import COLLISION, NOTHING_HELD, execute_grasp, place_gripper, plan_wrist
from sgdn.sim.world import World, mujoco

SETTINGS = SimSettings()
BOX = SceneObject("object1", "box", 1, 0.04, 0.2, 0.8)
BOX_XML = (  # 3 cm across x, 6 cm along y, 4 cm tall, at the origin
    '<body name="object1" pos="0 0 0.02"><freejoint/>'
    '<geom type="box" size="0.015 0.03 0.02" mass="0.2" friction="0.8 0.005 0.0001"/></body>'
)
NOTCHED_WALL = (  # a wall along y at x = 2.6 cm with a 2 cm gap facing the box's middle
    '<geom type="box" pos="0.036 0.055 0.06" size="0.01 0.045 0.06"/>'
    '<geom type="box" pos="0.036 -0.055 0.06" size="0.01 0.045 0.06"/>'
)


def top_down_pose(x: float, y: float, closing_angle: float, opening: float) -> GripperPose:
    """A world-frame pose at ``(x, y)`` on the 4 cm box top, closing along ``closing_angle``."""
    closing = np.array([math.cos(closing_angle), math.sin(closing_angle), 0.0])
    approach = np.array([0.0, 0.0, -1.0])
    rotation = np.stack([closing, np.cross(approach, closing), approach], axis=1)
    grasp = TriangleGrasp(0, 0, 0, 1)
    return GripperPose(
        position=np.array([x, y, 0.04]), rotation=rotation, opening=opening, base=0.05,
        depth=0.66, depth_source="pixel", normal_source="table", frame="world", grasp=grasp,
    )  # fmt: skip


def world_with(content: str, settings: SimSettings = SETTINGS) -> World:
    objects = [BOX] if BOX.name in content else []
    return World(assemble_scene(settings, content, objects), settings)


def test_fingers_sit_on_the_triangle():
    """Apex finger on the triangle's apex, base fingers on its base corners, seen by the
    camera at the grasp depth (the base spans d = 5 cm there)."""
    depth = np.full((128, 128), 0.65, np.float32)
    fx, fy, cx, cy = SETTINGS.intrinsics
    base_px = SETTINGS.gripper.base_m * fx / 0.65
    grasp = TriangleGrasp(70.0, 50.0, 2.0, 20.0, base=base_px)
    pose = grasp_to_pose(
        grasp, depth, SETTINGS.intrinsics, camera_to_world(SETTINGS), top_down=True
    )
    fingers = finger_layout(SETTINGS.gripper, pose.opening)
    points = pose.position + fingers[:, :2] @ pose.rotation[:, :2].T
    cam = camera_to_world(SETTINGS)
    local = (points - cam[:3, 3]) @ cam[:3, :3]  # world -> OpenCV camera frame
    pixels = np.stack([fx * local[:, 0] / local[:, 2] + cx, fy * local[:, 1] / local[:, 2] + cy], 1)
    np.testing.assert_allclose(pixels[0], grasp.apex, atol=1e-6)
    corners = grasp.base_corners
    order = np.argsort(pixels[1:, 0]), np.argsort(corners[:, 0])
    np.testing.assert_allclose(pixels[1:][order[0]], corners[order[1]], atol=1e-6)


def test_simulated_fingers_match_the_layout_and_the_opening():
    world = world_with("")
    pose = top_down_pose(0.1, -0.05, 0.7, 0.05)
    plan = plan_wrist(pose, SETTINGS)
    place_gripper(world, plan)
    names = ["apex_finger0", "base_finger0", "base_finger1"]
    ids = [mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_GEOM, n) for n in names]
    seen = world.data.geom_xpos[ids][:, :2]
    expected = (
        plan.start[:2]
        + finger_layout(SETTINGS.gripper, plan.opening_m)[:, :2] @ plan.rotation[:2, :2].T
    )
    np.testing.assert_allclose(seen, expected, atol=1e-6)
    assert plan.opening_m == pytest.approx(0.05 + 2 * SETTINGS.gripper.pregrasp_margin_m)
    world.close()


@pytest.mark.parametrize("kind", ["three-finger", "parallel"])
def test_closing_stops_at_the_faces_with_limited_force(kind):
    settings = SETTINGS.with_overrides(gripper={"kind": kind})
    world = world_with(BOX_XML, settings)
    outcome = execute_grasp(world, top_down_pose(0.0, 0.0, 0.0, 0.045))
    assert outcome.success, outcome.detail
    # fingers stop on the 3 cm faces: axes one finger radius outside, minus a little contact softness
    expected = 0.03 + 2 * settings.gripper.finger_radius_m
    assert outcome.opening_m == pytest.approx(expected, abs=0.002)
    assert outcome.rise_m > settings.trial.success_lift_m and outcome.max_speed < 1.0
    forces = np.abs(world.data.actuator_force[world.servos])
    assert np.all(forces <= settings.gripper.max_force_n * 1.001)
    assert np.all(forces > 0.9 * settings.gripper.max_force_n)  # squeezing, at the limit
    world.close()


def test_closing_on_nothing_closes_the_gripper():
    world = world_with(BOX_XML)
    outcome = execute_grasp(world, top_down_pose(0.12, 0.1, 0.0, 0.045))
    assert outcome.reason == NOTHING_HELD
    assert outcome.opening_m == pytest.approx(min_opening(SETTINGS.gripper), abs=1e-3)
    world.close()


def test_the_single_finger_fits_the_notch_and_the_flipped_grasp_hits_the_wall():
    world = world_with(BOX_XML + NOTCHED_WALL)
    outcome = execute_grasp(world, top_down_pose(0.0, 0.0, 0.0, 0.045))  # apex into the notch
    assert outcome.success, outcome.detail
    world.close()
    world = world_with(BOX_XML + NOTCHED_WALL)
    flipped = execute_grasp(world, top_down_pose(0.0, 0.0, math.pi, 0.045))  # base at the wall
    assert flipped.reason == COLLISION and not flipped.success
    world.close()


def test_bad_gripper_settings_say_what_is_wrong():
    with pytest.raises(ValueError, match="gripper.base_m"):
        GripperSettings(base_m=-0.05)
    with pytest.raises(ValueError, match="three-finger"):
        GripperSettings(kind="four-finger")
    with pytest.raises(ValueError, match="2 finger radii"):
        GripperSettings(base_m=0.006)
    with pytest.raises(ValueError, match="unknown settings groups"):
        SETTINGS.with_overrides(hand={"kind": "parallel"})
    assert SIDES == ("apex", "base")
