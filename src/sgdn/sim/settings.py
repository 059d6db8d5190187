"""Every setting of a simulated grasp trial, in SI units (metres, seconds, newtons, kilograms).

Frames: the world has ``z`` up and the table top at ``z = 0``; the camera hangs
``camera.height_m`` above the table centre looking straight down, with image columns along
world ``+x`` and image rows along world ``-y``. The gripper frame follows :mod:`sgdn.pose`:
``x`` closes towards the single finger (apex), ``y`` runs along the two-finger base, ``z`` is
the approach direction (down into the table).

The scene scale is the synthetic generator's (:class:`sgdn.data.synth.SynthConfig`): the
camera is placed so that the gripper base ``d`` spans 40 px of a 320 px image at the table
(16 px of the demo's 128 px scenes), so rendered scenes look like the scenes the demo model
was trained on.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from sgdn.gripper import PAPER_GRIPPER, Gripper

GRIPPER_KINDS = ("three-finger", "parallel")
POLICIES = (
    "model",
    "flipped",
    "symmetric",
    "symmetric-checked",
    "oracle",
    "random",
)  # see sgdn.sim.policies
SCENE_KINDS = ("all", "one-way", "single")


def _check_positive(owner: str, **values: float) -> None:
    for name, value in values.items():
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{owner}.{name} must be a finite number > 0, got {value!r}")


def _check_range(owner: str, name: str, pair: tuple[float, float], low: float = 0.0) -> None:
    if len(pair) != 2 or not low <= pair[0] <= pair[1]:
        raise ValueError(
            f"{owner}.{name} must be (min, max) with {low} <= min <= max, got {pair!r}"
        )


@dataclass(frozen=True)
class GripperSettings(Gripper):
    """The simulated gripper: its size (:class:`sgdn.gripper.Gripper`, metres: ``base_m``,
    ``stroke_m``, ``finger_radius_m``; the base ``d`` sets the camera scale too) and how it is
    built and moves. Defaults: the ``Gripper``'s size, fingers 10 cm long, 15 N per side."""

    kind: str = "three-finger"  # "three-finger" (1 finger vs 2) or "parallel" (jaw vs jaw)
    finger_length_m: float = 0.10  # palm to fingertip: reaches past 8 cm tall objects
    jaw_width_m: float = 0.02  # parallel jaws only: pad width along the base axis
    max_force_n: float = 15.0  # closing force limit per side: holds 0.4 kg at friction 0.6
    closing_speed_m_s: float = 0.15  # finger speed before contact (force / joint damping)
    pregrasp_margin_m: float = 0.008  # each side opens wider than asked: absorbs width errors
    grasp_depth_m: float = 0.025  # fingertips go this far below the grasp point's surface
    table_clearance_m: float = 0.004  # ... but stop this far above the table

    def __post_init__(self) -> None:
        if self.kind not in GRIPPER_KINDS:
            raise ValueError(f"gripper kind must be one of {GRIPPER_KINDS}, got {self.kind!r}")
        super().__post_init__()  # the size
        _check_positive(
            "gripper",
            stroke_m=self.stroke_m,  # the simulated fingers need a stroke
            finger_length_m=self.finger_length_m,
            jaw_width_m=self.jaw_width_m,
            max_force_n=self.max_force_n,
            closing_speed_m_s=self.closing_speed_m_s,
        )
        if self.stroke_m <= 4 * self.finger_radius_m:
            raise ValueError(
                f"gripper.stroke_m ({self.stroke_m}) must exceed 4 finger radii "
                f"({4 * self.finger_radius_m}) so the open fingers leave room for an object"
            )
        if self.base_m <= 2 * self.finger_radius_m:
            raise ValueError(
                f"gripper.base_m ({self.base_m}) must exceed 2 finger radii "
                f"({2 * self.finger_radius_m}): the two base fingers would overlap"
            )
        for name in ("pregrasp_margin_m", "grasp_depth_m", "table_clearance_m"):
            if getattr(self, name) < 0:
                raise ValueError(f"gripper.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class CameraSettings:
    """The fixed top-down RGB-D camera (OpenCV pinhole intrinsics in pixels)."""

    image_size: int = 128  # square images; 128 is the demo model's scene size
    height_m: float = 0.7  # above the table: the synthetic scenes' table depth
    rgb_noise: float = 4.0  # pixel noise std in grey levels, as the synthetic scenes
    depth_noise_m: float = 0.001  # depth noise std, as the synthetic scenes

    def __post_init__(self) -> None:
        if not isinstance(self.image_size, int) or self.image_size < 32:
            raise ValueError(f"camera.image_size must be an integer >= 32, got {self.image_size}")
        _check_positive("camera", height_m=self.height_m)
        if self.rgb_noise < 0 or self.depth_noise_m < 0:
            raise ValueError("camera.rgb_noise and camera.depth_noise_m must be >= 0")


@dataclass(frozen=True)
class SceneSettings:
    """What lies on the table; ranges are drawn per object from the trial's seed."""

    kind: str = "all"  # "all" (1-4 objects, walls, clutter), "one-way", "single"
    object_height_m: tuple[float, float] = (0.02, 0.08)  # the synthetic scenes' heights
    mass_kg: tuple[float, float] = (0.05, 0.4)  # per object
    friction: tuple[float, float] = (0.6, 1.0)  # sliding friction of objects
    wall_height_m: float = 0.12  # walls are taller than any object, as in the synthetic depth
    tray: bool = True  # walls just outside the view: the labels count the image border blocked
    max_clutter: int = 2  # small loose pieces per "all" scene (obstacles, not targets)
    one_way_attempts: int = 1000  # layouts tried per one-way trial (about 1 in 50 is one-way)

    def __post_init__(self) -> None:
        if self.kind not in SCENE_KINDS:
            raise ValueError(f"scene kind must be one of {SCENE_KINDS}, got {self.kind!r}")
        _check_range("scene", "object_height_m", self.object_height_m, low=0.005)
        _check_range("scene", "mass_kg", self.mass_kg, low=1e-3)
        _check_range("scene", "friction", self.friction, low=0.05)
        _check_positive("scene", wall_height_m=self.wall_height_m)
        if self.max_clutter < 0 or self.one_way_attempts < 1:
            raise ValueError("scene.max_clutter must be >= 0 and scene.one_way_attempts >= 1")


@dataclass(frozen=True)
class TrialSettings:
    """The motion of one grasp trial and what counts as success."""

    timestep_s: float = 0.002  # physics step; the stability tests run at this step
    approach_m: float = 0.12  # the wrist starts this far back along the approach axis
    approach_speed_m_s: float = 0.3  # descent speed of the wrist
    close_s: float = 0.6  # time given to the fingers to close
    lift_m: float = 0.10  # lift height after closing
    lift_speed_m_s: float = 0.2  # lift speed
    hold_s: float = 1.0  # hold at the top before judging
    success_lift_m: float = 0.05  # the object must have risen this much and still be held

    def __post_init__(self) -> None:
        _check_positive(
            "trial",
            timestep_s=self.timestep_s,
            approach_m=self.approach_m,
            approach_speed_m_s=self.approach_speed_m_s,
            close_s=self.close_s,
            lift_m=self.lift_m,
            lift_speed_m_s=self.lift_speed_m_s,
            hold_s=self.hold_s,
            success_lift_m=self.success_lift_m,
        )
        if self.timestep_s > 0.005:
            raise ValueError(
                f"trial.timestep_s {self.timestep_s} is too coarse for 4 mm fingers; use <= 0.005"
            )
        if self.success_lift_m > self.lift_m:
            raise ValueError("trial.success_lift_m cannot exceed trial.lift_m")


@dataclass(frozen=True)
class SimSettings:
    """All settings of a trial run; :meth:`as_dict` is what the JSON report stores."""

    gripper: GripperSettings = field(default_factory=GripperSettings)
    camera: CameraSettings = field(default_factory=CameraSettings)
    scene: SceneSettings = field(default_factory=SceneSettings)
    trial: TrialSettings = field(default_factory=TrialSettings)

    @property
    def pixels_per_metre(self) -> float:
        """Image pixels per metre at the table: the base ``d`` spans 40 px of 320."""
        base_px = PAPER_GRIPPER.base_px * self.camera.image_size / 320.0
        return base_px / self.gripper.base_m

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """``(fx, fy, cx, cy)`` in pixels; the principal point is the image centre."""
        focal = self.pixels_per_metre * self.camera.height_m
        centre = (self.camera.image_size - 1) / 2.0
        return (focal, focal, centre, centre)

    def with_overrides(self, **groups: dict) -> SimSettings:
        """A copy with fields replaced per group, e.g. ``gripper={"kind": "parallel"}``."""
        unknown = set(groups) - {"gripper", "camera", "scene", "trial"}
        if unknown:
            raise ValueError(f"unknown settings groups {sorted(unknown)}")
        changed = {
            name: dataclasses.replace(getattr(self, name), **values)
            for name, values in groups.items()
        }
        return dataclasses.replace(self, **changed)

    def as_dict(self) -> dict:
        out = dataclasses.asdict(self)
        out["pixels_per_metre"] = self.pixels_per_metre
        out["intrinsics"] = list(self.intrinsics)
        return out
