"""The one gripper description: metres, and its view in pixels (sgdn.gripper)."""

from __future__ import annotations

import pytest

from sgdn.data.synth import SynthConfig
from sgdn.geometry import DEFAULT_BASE_PX
from sgdn.gripper import Gripper, GripperPixels
from sgdn.sim.settings import GripperSettings, SimSettings


def test_the_pixel_view_defaults_are_the_papers():
    paper = GripperPixels()
    assert (paper.base_px, paper.max_opening_px, paper.finger_radius_px) == (40.0, 150.0, 3.0)
    assert paper.base_px == DEFAULT_BASE_PX
    # the paper's gripper seen at the 320 px scene scale, where d = 5 cm spans 40 px
    assert Gripper(0.05, 0.1875, 0.00375).in_pixels(800.0) == paper
    assert SynthConfig(image_size=320).gripper_px() == paper


def test_metres_to_pixels_and_back():
    gripper = Gripper(base_m=0.05, stroke_m=0.15, finger_radius_m=0.004)
    pixels = gripper.in_pixels(800.0, clearance_px=2.5)
    assert (pixels.base_px, pixels.max_opening_px) == pytest.approx((40.0, 120.0))
    assert pixels.finger_radius_px == pytest.approx(3.2) and pixels.clearance_px == 2.5
    back = pixels.in_metres(800.0)
    assert back.base_m == pytest.approx(gripper.base_m, rel=1e-12)
    assert back.stroke_m == pytest.approx(gripper.stroke_m, rel=1e-12)
    assert back.finger_radius_m == pytest.approx(gripper.finger_radius_m, rel=1e-12)
    assert GripperPixels(33.0, 2.0, 99.0).in_metres(1000.0).in_pixels(1000.0) == GripperPixels(
        33.0, 2.0, 99.0
    )


def test_the_simulated_gripper_is_a_gripper_with_its_size():
    settings = SimSettings()
    assert isinstance(settings.gripper, Gripper)
    size = Gripper()
    assert (settings.gripper.base_m, settings.gripper.stroke_m) == (size.base_m, size.stroke_m)
    assert settings.gripper.finger_radius_m == size.finger_radius_m
    assert settings.as_dict()["gripper"]["base_m"] == 0.05
    # the camera scale comes from the base: d spans the paper's 40 px of a 320 px image
    assert settings.pixels_per_metre * settings.gripper.base_m == pytest.approx(16.0)


def test_bad_sizes_say_which_value_and_unit():
    with pytest.raises(ValueError, match=r"gripper.base_m must be a length > 0 in metres"):
        Gripper(base_m=0.0)
    with pytest.raises(ValueError, match="gripper.stroke_m"):
        Gripper(stroke_m=float("nan"))
    with pytest.raises(ValueError, match="gripper.finger_radius_m"):
        Gripper(finger_radius_m=None)
    with pytest.raises(ValueError, match="stroke_m=..."):
        Gripper(stroke_m=None).in_pixels(800.0)
    with pytest.raises(ValueError, match="pixels per metre"):
        Gripper().in_pixels(0.0)
    with pytest.raises(ValueError, match="base_px must be > 0 pixels"):
        GripperPixels(base_px=-1.0)
    with pytest.raises(ValueError, match="gripper.stroke_m must be a finite number"):
        GripperSettings(stroke_m=None)  # the simulated fingers need a stroke
