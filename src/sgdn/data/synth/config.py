"""What a synthetic scene is made of: :class:`SynthConfig`, the object types and styles, and
the seed of each scene of a dataset (:func:`scene_seed`).

Sizes are given for 320 x 320 scenes and scale with ``image_size / 320``.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from sgdn.gripper import PAPER_GRIPPER, GripperPixels

OBJECT_TYPES = ("bar", "box", "disc", "L", "T", "mug")
BASIC_TYPES = ("bar", "box", "disc")
STYLES = ("plain", "tabletop")


@dataclass(frozen=True)
class SynthConfig:
    """Scene generation knobs (sizes in pixels at 320 x 320; they scale with image_size)."""

    image_size: int = 320  # square scenes; small sizes (128-160) train fast on a CPU
    min_objects: int = 1
    max_objects: int = 4
    object_types: tuple[str, ...] = OBJECT_TYPES  # BASIC_TYPES for an easier task
    wall_prob: float = 0.3  # chance of a wall along one border (a non-object obstacle)
    near_prob: float = 0.3  # chance an object is pushed close to a wall / another object
    min_gap_px: float = 3.0  # objects never touch
    texture: float = 1.0  # table texture strength, 0 = plain
    lighting: float = 1.0  # lighting gradient strength, 0 = uniform
    noise: float = 4.0  # pixel noise (std in grey levels)
    label_radius_px: float = 1.5  # label pixels within this radius of a feasible centre
    rect_spacing_px: float = 6.0  # ground-truth rectangles along a grasp line, this far apart
    base_px: float | None = None  # gripper base d; None: 40 * image_size / 320 (the paper's)
    camera_height_m: float = 0.7  # depth of the table
    gripper: GripperPixels = field(default_factory=GripperPixels)  # base_px overrides its base
    # "plain": the scenes above. "tabletop": domain-randomised to look like real tabletop
    # photos (:func:`sgdn.data.synth.tabletop.render_tabletop`): a table of random colour
    # and texture on a darker floor, textured multi-coloured objects, soft shadows, lighting
    # gradients, flat distractors printed on the table, blur and sensor noise, objects from
    # 0.45x to 1x their size (a higher or lower camera). Labels stay exact: only what is drawn
    # changes, never what the labeller sees (distractors are flat: neither grasps nor
    # obstacles).
    style: str = "plain"

    def __post_init__(self) -> None:
        unknown = set(self.object_types) - set(OBJECT_TYPES)
        if unknown or not self.object_types:
            raise ValueError(f"object_types must be a non-empty subset of {OBJECT_TYPES}")
        if not 1 <= self.min_objects <= self.max_objects:
            raise ValueError("need 1 <= min_objects <= max_objects")
        if self.image_size < 32:
            raise ValueError(f"image_size must be >= 32, got {self.image_size}")
        for name in ("wall_prob", "near_prob"):
            value = getattr(self, name)
            if not 0 <= value <= 1:  # NaN fails too
                raise ValueError(f"{name} is a probability in [0, 1], got {value}")
        for name in ("texture", "lighting", "noise", "min_gap_px", "label_radius_px"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.base_px is not None and not self.base_px > 0:
            raise ValueError(f"base_px must be > 0 pixels (or None), got {self.base_px}")
        if self.style not in STYLES:
            raise ValueError(f"style must be one of {STYLES}, got {self.style!r}")

    @property
    def scale(self) -> float:
        return self.image_size / 320.0

    def gripper_px(self) -> GripperPixels:
        """The labeller's gripper at this scene size: :attr:`gripper` (for 320 px scenes) with
        its fingertips (at least 1 px) and clearance (at least 2 px) scaled by :attr:`scale`,
        the stroke as it is, and the base ``base_px``, else the paper's 40 px scaled."""
        base = PAPER_GRIPPER.base_px * self.scale if self.base_px is None else self.base_px
        s = self.scale
        return replace(
            self.gripper,
            base_px=base,
            finger_radius_px=max(1.0, self.gripper.finger_radius_px * s),
            clearance_px=max(2.0, self.gripper.clearance_px * s),
        )


def scene_seed(seed: int, index: int) -> int:
    """The seed of scene ``index`` of a dataset seeded with ``seed``."""
    return int(np.random.SeedSequence([int(seed), int(index)]).generate_state(1)[0])
