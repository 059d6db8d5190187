"""The detector's pose stage: 7D gripper poses of detected grasps from depth and intrinsics
(:func:`sgdn.pose.grasp_to_pose`)."""

from __future__ import annotations

import numpy as np

from sgdn.detect.results import Detection
from sgdn.gripper import Gripper
from sgdn.pose import grasp_to_pose


def add_poses(
    result: Detection,
    depth: np.ndarray,
    intrinsics,
    camera_to_world: np.ndarray | None = None,
    top_down: bool = False,
    gripper: Gripper | None = None,
) -> None:
    """Set ``result.poses`` and ``result.pose_errors``: per grasp its pose, or None and why
    (missing depth, an opening beyond ``gripper``'s stroke). ``depth`` is ``float [H, W]``
    metres of the image, ``intrinsics`` ``(fx, fy, cx, cy)``; with ``gripper`` (metres) each
    grasp with a pose takes the gripper's physical base."""
    if depth.shape[:2] != tuple(result.image_size):
        raise ValueError(
            f"depth map shape {depth.shape} does not match the image {tuple(result.image_size)}"
        )
    poses, errors = [], []
    for index, grasp in enumerate(result.grasps):
        try:
            pose = grasp_to_pose(
                grasp, depth, intrinsics, camera_to_world, top_down, gripper=gripper
            )
        except ValueError as error:  # per grasp: missing depth, opening beyond the stroke
            poses.append(None)
            errors.append(str(error))
            continue
        poses.append(pose)
        errors.append(None)
        result.grasps[index] = pose.grasp
    result.poses, result.pose_errors = poses, errors
