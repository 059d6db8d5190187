"""The unsymmetrical three-finger gripper: one description in metres, and its view in pixels.

The gripper has one finger on one side (the apex) and two on the other (the base). Its size:

* base ``d``: the distance between the two base fingers, across the closing direction
  ``theta`` (the triangle grasp's ``base``);
* stroke: the widest opening between the single finger and the base, along ``theta`` (the
  triangle grasp's largest ``width``);
* finger radius: the radius of a fingertip's footprint, the free space a finger needs.

:class:`Gripper` is the physical gripper in metres: 7D poses (:mod:`sgdn.pose`) and the
simulator (:class:`sgdn.sim.settings.GripperSettings`, a ``Gripper`` with the simulator's own
settings) read it. :class:`GripperPixels` is the same gripper in image pixels, as the geometric
labeller (:mod:`sgdn.data.labeller`) sees it: :meth:`Gripper.in_pixels` gives it at a scale
(image pixels per metre at the grasped surface), :meth:`GripperPixels.in_metres` goes back.

The paper gives the gripper in pixels only: ``d`` = 40 px
(:data:`sgdn.geometry.DEFAULT_BASE_PX`), a 150 px stroke (its width scale) and 3 px fingertips;
these are :class:`GripperPixels`' defaults (:data:`PAPER_GRIPPER`), for 320 px scenes (the
synthetic scenes scale them with the image, :meth:`sgdn.data.synth.SynthConfig.gripper_px`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sgdn.geometry import DEFAULT_BASE_PX


def _check_length(name: str, value: float, unit: str) -> None:
    try:
        ok = math.isfinite(value) and value > 0
    except TypeError:  # None, a string
        ok = False
    if not ok:
        raise ValueError(f"{name} must be a length > 0 in {unit}, got {value!r}")


@dataclass(frozen=True)
class Gripper:
    """The three-finger gripper's size in metres (module docstring). Defaults: the simulated
    gripper, a typical unsymmetrical three-finger one (5 cm base, 15 cm stroke, 4 mm
    fingertips); the simulator's camera sees its base as the paper's 40 px of a 320 px image."""

    base_m: float = 0.05  # d: spacing of the two base fingers
    stroke_m: float | None = 0.15  # widest opening; None: not known (poses do not check it)
    finger_radius_m: float = 0.004  # fingertip radius

    def __post_init__(self) -> None:
        _check_length("gripper.base_m", self.base_m, "metres")
        if self.stroke_m is not None:
            _check_length("gripper.stroke_m", self.stroke_m, "metres")
        _check_length("gripper.finger_radius_m", self.finger_radius_m, "metres")

    def in_pixels(
        self, pixels_per_metre: float, clearance_px: float | None = None
    ) -> GripperPixels:
        """The gripper in image pixels at ``pixels_per_metre`` (at the grasped surface).

        ``clearance_px`` is the labeller's opening beyond the object (default: the paper's
        6 px, :class:`GripperPixels`); a gripper without a stroke cannot be given in pixels.
        """
        _check_length("pixels_per_metre", pixels_per_metre, "pixels per metre")
        if self.stroke_m is None:
            raise ValueError("the labeller needs the gripper's stroke: give Gripper(stroke_m=...)")
        return GripperPixels(
            base_px=self.base_m * pixels_per_metre,
            finger_radius_px=self.finger_radius_m * pixels_per_metre,
            max_opening_px=self.stroke_m * pixels_per_metre,
            clearance_px=GripperPixels.clearance_px if clearance_px is None else clearance_px,
        )


@dataclass(frozen=True)
class GripperPixels:
    """The three-finger gripper in image pixels, as the geometric labeller sees it.

    Defaults: the paper's gripper (module docstring). ``clearance_px`` is how the labeller
    opens it: opening = the object's extent along the closing line + ``2 * clearance_px``.
    """

    base_px: float = DEFAULT_BASE_PX  # d: distance between the two base fingers (paper: 40 px)
    finger_radius_px: float = 3.0  # fingertip footprint: fingers need this much free space
    max_opening_px: float = 150.0  # the gripper's stroke (paper's width scale)
    clearance_px: float = 6.0  # opening = object extent + 2 * clearance along the closing line

    def __post_init__(self) -> None:
        for name in ("base_px", "finger_radius_px", "max_opening_px"):
            if not getattr(self, name) > 0:  # NaN fails too
                raise ValueError(f"gripper {name} must be > 0 pixels, got {getattr(self, name)}")
        if not self.clearance_px >= 0:
            raise ValueError(f"gripper clearance_px must be >= 0, got {self.clearance_px}")

    def in_metres(self, pixels_per_metre: float) -> Gripper:
        """The physical gripper this view shows at ``pixels_per_metre`` (the clearance, a
        labelling choice, is not part of it)."""
        _check_length("pixels_per_metre", pixels_per_metre, "pixels per metre")
        return Gripper(
            base_m=self.base_px / pixels_per_metre,
            stroke_m=self.max_opening_px / pixels_per_metre,
            finger_radius_m=self.finger_radius_px / pixels_per_metre,
        )


PAPER_GRIPPER = GripperPixels()
"""The paper's gripper in pixels of a 320 px scene: 40 px base, 150 px stroke, 3 px fingertips."""
