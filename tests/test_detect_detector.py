"""GraspDetector: inputs, mapping back to original pixels, poses, drawing."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sgdn.config import AugmentConfig, DataConfig, DetectConfig, ExperimentConfig, ModelConfig
from sgdn.detect.detector import Detection, GraspDetector
from sgdn.detect.drawing import overlay_panel, save_png
from sgdn.detect.inputs import load_rgb
from sgdn.model import GraspOutputs

K = 36


class BrightSpotModel(torch.nn.Module):
    """Grasp probability follows brightness; angle 90 deg everywhere; width 30 input px."""

    def forward(self, images):
        b, _, h, w = images.shape
        brightness = images.mean(dim=1)
        confidence = torch.stack([torch.zeros_like(brightness), 20 * (brightness - 0.5)], dim=1)
        angle = torch.full((b, K, h, w), -5.0)
        angle[:, 9] = 5.0  # class 9 of 36 = 90 degrees
        return GraspOutputs(confidence, angle, torch.full((b, 1, h, w), 30 / 150))


def make_detector(model, input_size=64, scale=1.0, base_px=None, gripper=None, **detect):
    """A :class:`GraspDetector` of ``model`` whose config says only what these tests set:
    the input size, the resize, the triangle base and ``detect`` fields."""
    cfg = ExperimentConfig(
        model=ModelConfig(num_angle_bins=K, input_size=input_size),
        data=DataConfig(augment=AugmentConfig(scale=scale), gripper_base_px=base_px),
        detect=DetectConfig(**detect),
    )
    return GraspDetector(model, cfg, gripper=gripper)


def spot_image(height=96, width=128, x=70, y=50):
    """A dark image with a bright spot peaking at pixel (x, y) (x = column, y = row)."""
    rows, cols = np.mgrid[0:height, 0:width]
    spot = 255 * np.exp(-((cols - x) ** 2 + (rows - y) ** 2) / 18.0)
    return np.repeat(np.clip(40 + spot, 0, 255).astype(np.uint8)[:, :, None], 3, axis=2)


@pytest.mark.parametrize("scale", [1.0, 0.5])
def test_detects_bright_spot_in_original_pixels(scale):
    detector = make_detector(BrightSpotModel(), scale=scale)
    result = detector.detect(spot_image())
    assert isinstance(result, Detection)
    best = result.best
    assert abs(best.x - 70) <= 1.5 and abs(best.y - 50) <= 1.5
    assert best.theta == pytest.approx(math.pi / 2, abs=1e-6)
    assert best.width == pytest.approx(30 / scale, rel=1e-6)
    assert best.base == 40.0  # the gripper's d in original pixels, whatever the resize
    x_in, y_in = result.affine @ [best.x, best.y, 1.0]  # back on an integer input pixel
    assert (x_in, y_in) == pytest.approx((round(x_in), round(y_in)), abs=1e-6)


def test_batch_paths_top_k_and_no_grasp(tmp_path):
    import cv2

    path = tmp_path / "spot.png"
    cv2.imwrite(str(path), spot_image()[:, :, ::-1])
    dark = np.full((80, 80, 3), 10, np.uint8)
    detector = make_detector(BrightSpotModel(), scale=0.5)
    from_path, none = detector.detect([path, dark], top_k=3)
    assert abs(from_path.best.x - 70) <= 1.5
    assert len(from_path.grasps) >= 1 and none.grasps == [] and none.best is None
    np.testing.assert_array_equal(load_rgb(path), spot_image())


def test_bad_inputs_say_what_was_expected(tmp_path):
    detector = make_detector(BrightSpotModel())
    with pytest.raises(TypeError, match="numpy uint8 array"):
        detector.detect(42)
    with pytest.raises(ValueError, match=r"\[H, W, 3\]"):
        detector.detect(np.zeros((10, 10), np.uint8))
    with pytest.raises(ValueError, match="uint8"):
        detector.detect(np.zeros((10, 10, 3), np.float32))
    with pytest.raises(FileNotFoundError):
        detector.detect(tmp_path / "missing.png")
    with pytest.raises(ValueError, match="both depth and intrinsics"):
        detector.detect(spot_image(), intrinsics=(100.0, 100.0, 64.0, 48.0))
    # depth alone guides the object crop and gives no pose
    assert detector.detect(spot_image(), depth=np.ones((96, 128))).poses is None


def test_poses_and_overlay(tmp_path):
    detector = make_detector(BrightSpotModel())
    depth = np.full((96, 128), 0.8, np.float32)
    result = detector.detect(
        spot_image(), depth=depth, intrinsics=(500, 500, 64, 48), return_maps=True
    )
    (pose,) = result.poses
    assert pose.position[2] == pytest.approx(0.8)
    np.testing.assert_allclose(pose.closing, [0, -1, 0], atol=1e-6)
    assert set(result.as_dict()) >= {"grasps", "poses", "angles"}
    panel = overlay_panel(spot_image(), result.grasps, result.maps)
    assert panel.shape[0] == 96 and panel.shape[1] == 128 + 3 * 96
    assert save_png(tmp_path / "o.png", panel).stat().st_size > 0


def test_a_gripper_in_metres_sets_the_base_of_grasps_with_a_pose():
    from sgdn.gripper import Gripper

    depth = np.full((96, 128), 0.8, np.float32)  # 0.8 / 500 = 1.6 mm per pixel
    sized = make_detector(BrightSpotModel(), gripper=Gripper(0.032, None))
    result = sized.detect(spot_image(), depth=depth, intrinsics=(500, 500, 64, 48))
    assert result.best.base == pytest.approx(20.0) and result.poses[0].base == 0.032
    assert make_detector(BrightSpotModel()).detect(spot_image()).best.base == 40
    tight = make_detector(BrightSpotModel(), gripper=Gripper(0.03, 0.01))
    result = tight.detect(spot_image(), depth=depth, intrinsics=(500, 500, 64, 48))
    assert result.poses == [None] and "stroke" in result.pose_errors[0]
    assert result.best.base == 40.0  # no pose: the model's pixels stay


def test_real_model_runs_end_to_end():
    from sgdn.model import build_model

    torch.manual_seed(0)
    model = build_model(ModelConfig(backbone="resnet18", num_angle_bins=K, input_size=64))
    detector = make_detector(model, confidence_threshold=0.0)
    results = detector.detect(np.stack([spot_image(), spot_image(x=30)]), top_k=4)
    assert len(results) == 2
    for r in results:
        assert 1 <= len(r.grasps) <= 4
        for g in r.grasps:
            assert 0 <= g.x < 128 and 0 <= g.y < 96
