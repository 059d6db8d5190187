"""Synthetic top-down table scenes: the project's embedded default data.

An overhead camera looks at a textured table under varying light, with one to several objects:
bars, boxes, discs (any grasp angle), L and T shapes, mug-like shapes with a handle, optional
walls along the image border, and objects placed near walls or near each other so that only
one direction fits. Each scene has RGB, depth (metres; the table at ``camera_height_m``) and an
object-id mask, a triangle label from the geometric labeller (:mod:`sgdn.data.labeller`) and
**directional** ground-truth rectangles ``[x, y, theta, opening, base]`` (a grasp feasible in
both directions gives two rows, ``theta`` and ``theta + pi``).

Sizes are given for 320 x 320 scenes and scale with ``image_size / 320``: a smaller scene is
the same table seen from farther away (the gripper's base ``d`` too, unless ``base_px`` is set).

Scenes are deterministic per seed: :func:`generate_scene` ``(seed, cfg)``;
:class:`SynthDataset` ``(num, seed, cfg)`` gives scene ``i`` the seed
:func:`scene_seed` ``(seed, i)``. Dataset spec: ``synth:N`` or ``synth:N:SEED`` or
``synth:N:SEED:SIZE`` (in-memory scenes), e.g. ``synth:500:0:160``, and
``synth:N:SEED:SIZE:tabletop`` for the domain-randomised look of real tabletop photos.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from sgdn.data.labeller import (
    OBSTACLE,
    GraspLabelAccumulator,
    feasible_grasps,
    spread_directions,
)
from sgdn.data.sample import GroundTruth, Sample
from sgdn.geometry import TWO_PI, direction, wrap_angle
from sgdn.gripper import GripperPixels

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
    # photos (:func:`_render_tabletop`): a table of random colour and texture on a darker floor,
    # textured multi-coloured objects, soft shadows, lighting gradients, flat distractors
    # printed on the table, blur and sensor noise, objects from 0.45x to 1x their size (a
    # higher or lower camera). Labels stay exact: only what is drawn changes, never what
    # the labeller sees (distractors are flat, so they are neither grasps nor obstacles).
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
        """The gripper at this scene size: :attr:`gripper` (for 320 px scenes) with its base,
        fingertips and clearance scaled by :attr:`scale` (the stroke is not), the base
        ``base_px`` when given."""
        base = GripperPixels.base_px * self.scale if self.base_px is None else self.base_px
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


# --------------------------------------------------------------------------------------------
# Shapes: unions of bars (rotated rectangles) and discs


@dataclass
class _Part:
    kind: str  # "bar" or "disc"
    x: float
    y: float
    angle: float = 0.0  # bar axis direction
    length: float = 0.0
    thickness: float = 0.0
    radius: float = 0.0
    graspable: bool = True


def _make_object(kind: str, rng: np.random.Generator, s: float) -> list[_Part]:
    """Parts of an object centred at (0, 0)."""
    a = float(rng.uniform(0, TWO_PI))
    if kind == "bar":
        return [_Part("bar", 0, 0, a, rng.uniform(60, 140) * s, rng.uniform(10, 22) * s)]
    if kind == "box":
        return [_Part("bar", 0, 0, a, rng.uniform(50, 90) * s, rng.uniform(30, 48) * s)]
    if kind == "disc":
        return [_Part("disc", 0, 0, radius=rng.uniform(12, 30) * s)]
    if kind in ("L", "T"):
        la, lb = rng.uniform(55, 100) * s, rng.uniform(40, 80) * s
        ta, tb = rng.uniform(12, 20) * s, rng.uniform(12, 20) * s
        u, n = direction(a), direction(a + math.pi / 2)
        if kind == "L":
            corner = -u * (la / 2 - ta / 2)  # arm b starts at one end of arm a
        else:
            corner = np.zeros(2)  # the stem starts at the middle of the bar
        stem = corner + n * (lb / 2 + tb / 2 - 0.5)
        return [
            _Part("bar", 0, 0, a, la, tb),
            _Part("bar", float(stem[0]), float(stem[1]), a + math.pi / 2, lb, ta),
        ]
    if kind == "mug":
        radius = rng.uniform(18, 28) * s
        length, thick = rng.uniform(12, 18) * s, rng.uniform(7, 10) * s
        c = direction(a) * (radius + length / 2 - 1)
        return [
            _Part("disc", 0, 0, radius=radius),
            _Part("bar", float(c[0]), float(c[1]), a, length, thick, graspable=False),
        ]
    raise ValueError(f"unknown object type {kind!r}; known: {OBJECT_TYPES}")


def _bar_corners(p: _Part) -> np.ndarray:
    u, n = direction(p.angle) * p.length / 2, direction(p.angle + math.pi / 2) * p.thickness / 2
    c = np.array([p.x, p.y])
    return np.stack([c - u - n, c + u - n, c + u + n, c - u + n])


def _draw_parts(canvas: np.ndarray, parts: list[_Part], offset, value) -> None:
    import cv2

    ox, oy = offset
    for p in parts:
        if p.kind == "bar":
            pts = _bar_corners(p) + [ox, oy]
            cv2.fillPoly(canvas, [np.rint(pts * 16).astype(np.int32)], value, cv2.LINE_8, 4)
        else:
            centre = (int(round((p.x + ox) * 16)), int(round((p.y + oy) * 16)))
            cv2.circle(canvas, centre, int(round(p.radius * 16)), value, -1, cv2.LINE_8, 4)


def _extent(parts: list[_Part]) -> float:
    reach = 0.0
    for p in parts:
        if p.kind == "bar":
            reach = max(reach, float(np.abs(_bar_corners(p)).max()))
        else:
            reach = max(reach, abs(p.x) + p.radius, abs(p.y) + p.radius)
    return reach


# --------------------------------------------------------------------------------------------
# Scene layout


def _walls(cfg: SynthConfig, rng: np.random.Generator, occupancy: np.ndarray) -> list[tuple]:
    """Walls along borders: (x0, y0, x1, y1) boxes marked OBSTACLE in ``occupancy``."""
    size = cfg.image_size
    out = []
    if rng.random() < cfg.wall_prob:
        side = int(rng.integers(4))
        t = int(rng.uniform(14, 26) * cfg.scale)
        box = [
            (0, 0, t, size),
            (size - t, 0, size, size),
            (0, 0, size, t),
            (0, size - t, size, size),
        ][side]
        occupancy[box[1] : box[3], box[0] : box[2]] = OBSTACLE
        out.append(box)
    return out


def _place_objects(cfg: SynthConfig, rng: np.random.Generator, occupancy: np.ndarray):
    """Objects as (id, kind, parts in image coordinates); ``occupancy`` gets their ids."""
    import cv2

    size = cfg.image_size
    gap = max(1, int(round(cfg.min_gap_px * cfg.scale)))
    kernel = np.ones((2 * gap + 1, 2 * gap + 1), np.uint8)
    objects = []
    count = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    size_factor = float(rng.uniform(0.45, 1.0)) if cfg.style == "tabletop" else 1.0
    for obj_id in range(1, count + 1):
        kind = str(rng.choice(cfg.object_types))
        for _attempt in range(25):
            parts = _make_object(kind, rng, cfg.scale * size_factor)
            reach = _extent(parts)
            lo, hi = reach + 2, size - reach - 2
            if lo >= hi:
                continue
            x, y = rng.uniform(lo, hi, 2)
            if rng.random() < cfg.near_prob:
                x, y = _pushed(occupancy, parts, x, y, lo, hi, gap, rng)
            canvas = np.zeros_like(occupancy, dtype=np.uint8)
            _draw_parts(canvas, parts, (x, y), 1)
            grown = cv2.dilate((occupancy != 0).astype(np.uint8), kernel)
            if np.any(canvas & grown):
                continue
            occupancy[canvas > 0] = obj_id
            placed = [replace(p, x=p.x + x, y=p.y + y) for p in parts]
            objects.append((obj_id, kind, placed))
            break
    return objects


def _pushed(occupancy, parts, x, y, lo, hi, gap, rng):
    """Slide the object from (x, y) towards the nearest occupied pixel until just short of it."""
    occupied = np.argwhere(occupancy != 0)
    if occupied.size == 0:
        return x, y
    pick = occupied[np.argmin(((occupied - [y, x]) ** 2).sum(axis=1))]
    heading = np.array([pick[1] - x, pick[0] - y], np.float64)
    dist = float(np.hypot(*heading))
    if dist < 1:
        return x, y
    heading /= dist
    canvas = np.zeros_like(occupancy, dtype=np.uint8)
    best = (x, y)
    for step in np.arange(0, dist, 2.0):
        cx, cy = x + heading[0] * step, y + heading[1] * step
        if not (lo <= cx <= hi and lo <= cy <= hi):
            break
        canvas[:] = 0
        _draw_parts(canvas, parts, (cx, cy), 1)
        grown = np.zeros_like(canvas)
        grown[occupancy != 0] = 1
        if np.any(canvas[grown > 0]):
            break
        best = (cx, cy)
    # back off by the gap plus a random few pixels, so near but not always touching
    back = gap + float(rng.uniform(0, 6))
    return best[0] - heading[0] * back, best[1] - heading[1] * back


# --------------------------------------------------------------------------------------------
# Labels


def _label_scene(cfg: SynthConfig, objects, occupancy):
    gripper = cfg.gripper_px()
    acc = GraspLabelAccumulator(occupancy.shape, cfg.label_radius_px, gripper.base_px)
    spacing = max(1.0, cfg.rect_spacing_px * cfg.scale)
    for obj_id, _kind, parts in objects:
        for part in parts:
            if not part.graspable:
                continue
            if part.kind == "bar":
                _label_bar(acc, occupancy, obj_id, part, gripper, spacing)
            else:
                _label_disc(acc, occupancy, obj_id, part, gripper)
    return acc.finish()


def _label_bar(acc, occupancy, obj_id, part: _Part, gripper: GripperPixels, spacing: float):
    """Centres along the bar axis; the grasp closes across the bar, in either direction."""
    margin = min(part.length / 2 - 1, 2 * gripper.finger_radius_px)
    s = np.arange(-part.length / 2 + margin, part.length / 2 - margin + 1e-9, 1.0)
    if s.size == 0:
        return
    centers = np.array([part.x, part.y]) + s[:, None] * direction(part.angle)
    opening = part.thickness + 2 * gripper.clearance_px
    thetas = [part.angle + math.pi / 2, part.angle - math.pi / 2]
    ok = [feasible_grasps(occupancy, obj_id, centers, t, opening, gripper) for t in thetas]
    per_center = [
        [wrap_angle(t) for t, f in zip(thetas, fs, strict=True) if f]
        for fs in zip(*ok, strict=True)
    ]
    acc.add_directions(centers, per_center, opening)
    step = max(1, int(round(spacing)))
    for theta, feasible in zip(thetas, ok, strict=True):
        idx = np.nonzero(feasible)[0]
        # every `step`-th centre of each run of feasible centres, so no labelled run (e.g. an
        # isolated feasible end of the bar) is left without a ground-truth rectangle
        new_run = np.diff(idx, prepend=-2) > 1
        run_start = np.maximum.accumulate(np.where(new_run, idx, 0))
        idx = idx[(idx - run_start) % step == 0]
        acc.add_rectangles(centers[idx], np.full(idx.size, theta), opening)


def _label_disc(acc, occupancy, obj_id, part: _Part, gripper: GripperPixels, num: int = 16):
    """A round part closes from any side: unconstrained where all directions are feasible."""
    thetas = np.arange(num) * (TWO_PI / num)
    center = np.array([[part.x, part.y]])
    opening = 2 * part.radius + 2 * gripper.clearance_px
    ok = feasible_grasps(occupancy, obj_id, np.repeat(center, num, 0), thetas, opening, gripper)
    chosen = np.nonzero(ok)[0]
    if chosen.size == 0:
        return
    if chosen.size == num:
        acc.add_any_angle(center, opening)
    else:
        acc.add_directions(center, [spread_directions(thetas[chosen])], opening)
    acc.add_rectangles(np.repeat(center, chosen.size, 0), thetas[chosen], opening)


# --------------------------------------------------------------------------------------------
# Rendering


def _table(cfg: SynthConfig, rng: np.random.Generator) -> np.ndarray:
    import cv2

    size = cfg.image_size
    base = rng.uniform(60, 200, 3).astype(np.float32)
    coarse = rng.normal(0, 18 * cfg.texture, (6, 6, 1)).astype(np.float32)
    img = np.broadcast_to(base, (size, size, 3)).copy()
    img += cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC)[..., None]
    if cfg.texture:
        grain = rng.normal(0, 8 * cfg.texture, (size // 4, size // 4)).astype(np.float32)
        img += cv2.resize(grain, (size, size), interpolation=cv2.INTER_LINEAR)[..., None]
    if cfg.lighting:
        gx, gy = rng.uniform(-0.25, 0.25, 2) * cfg.lighting
        ramp = np.linspace(-1, 1, size, dtype=np.float32)
        img *= (1 + gx * ramp[None, :, None] + gy * ramp[:, None, None]).clip(0.4, 1.6)
    return img


def _object_colour(table_mean: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    for _ in range(20):
        colour = rng.uniform(0, 255, 3)
        if abs(colour.mean() - table_mean.mean()) > 45 or np.abs(colour - table_mean).max() > 90:
            return colour.astype(np.float32)
    return (255 - table_mean).astype(np.float32)


def _render(cfg: SynthConfig, rng, objects, walls, occupancy):
    import cv2

    size = cfg.image_size
    img = _table(cfg, rng)
    depth = np.full((size, size), cfg.camera_height_m, np.float32)
    table_mean = img.reshape(-1, 3).mean(axis=0)
    shadow_shift = rng.uniform(-3, 3, 2) * cfg.scale
    shade = np.zeros((size, size), np.uint8)
    for _, _, parts in objects:
        _draw_parts(shade, parts, tuple(shadow_shift), 1)
    for x0, y0, x1, y1 in walls:
        shade[y0:y1, x0:x1] = 1
    np.multiply(img, 0.75, out=img, where=(shade > 0)[..., None])  # in place, no gather
    for x0, y0, x1, y1 in walls:
        img[y0:y1, x0:x1] = rng.uniform(150, 230, 3).astype(np.float32)
        depth[y0:y1, x0:x1] = cfg.camera_height_m - 0.12
    for obj_id, _, _parts in objects:
        inside = occupancy == obj_id
        colour = _object_colour(table_mean, rng)
        height = rng.uniform(0.02, 0.08)
        np.copyto(img, colour, where=inside[..., None])
        depth[inside] = cfg.camera_height_m - height
    # soft edges and a little blur: the camera is not a perfect rasteriser
    img = cv2.GaussianBlur(img, (3, 3), 0.7)
    if cfg.noise:
        img += rng.normal(0, cfg.noise, img.shape).astype(np.float32)
    depth += rng.normal(0, 0.001, depth.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8), depth


Part = _Part
"""One part of an object (public name): ``kind`` ``"bar"`` (a rotated rectangle: centre
``(x, y)``, axis ``angle`` counter-clockwise on screen, ``length`` along it, ``thickness``
across) or ``"disc"`` (centre, ``radius``), in pixels; ``graspable`` False for a mug's handle."""


def layout_scene(cfg: SynthConfig, rng: np.random.Generator):
    """Where a scene's walls and objects go, in pixels (``x`` = column, ``y`` = row).

    Returns ``(walls, objects, occupancy)``: walls as ``(x0, y0, x1, y1)`` boxes along the
    border, objects as ``(id, kind, parts)`` with :data:`Part` lists in image coordinates, and
    the ``int32 [H, W]`` occupancy map (0 free, object ids, ``OBSTACLE`` for walls). Draws from
    ``rng`` exactly as :func:`generate_scene` does, so other renderers (``sgdn.sim``) can build
    the same layouts.
    """
    size = cfg.image_size
    occupancy = np.zeros((size, size), np.int32)
    walls = _walls(cfg, rng, occupancy)
    objects = _place_objects(cfg, rng, occupancy)
    return walls, objects, occupancy


def table_image(cfg: SynthConfig, rng: np.random.Generator) -> np.ndarray:
    """The textured, unevenly lit table as ``float32 [H, W, 3]`` RGB in 0-255 (no objects)."""
    return _table(cfg, rng)


def object_colour(table_mean: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """An RGB object colour (``float32 (3,)``, 0-255) that stands out from the table's mean."""
    return _object_colour(table_mean, rng)


def _texture(rng: np.random.Generator, size: int, strength: float) -> np.ndarray:
    """``float32 [size, size]`` zero-mean texture: smooth blotches, fine grain, and stripes
    (wood, fabric, print) for half of the draws; about ``strength`` grey levels."""
    import cv2

    cells = int(rng.integers(3, 12))
    coarse = rng.normal(0, 1, (cells, cells)).astype(np.float32)
    tex = cv2.resize(coarse, (size, size), interpolation=cv2.INTER_CUBIC)
    grain = rng.normal(0, 0.5, (size // 2, size // 2)).astype(np.float32)
    tex += cv2.resize(grain, (size, size), interpolation=cv2.INTER_LINEAR)
    if rng.random() < 0.5:
        angle, period = rng.uniform(0, math.pi), rng.uniform(3, 20)
        cols, rows = np.meshgrid(np.arange(size), np.arange(size))
        phase = (cols * math.cos(angle) + rows * math.sin(angle)) * TWO_PI / period
        tex += np.sin(phase).astype(np.float32)
    return tex * np.float32(strength)


def _tabletop_region(cfg: SynthConfig, rng, occupancy) -> np.ndarray:
    """``bool [H, W]`` table: a rotated rectangle holding every object with a margin, the floor
    outside it (some scenes are all table)."""
    import cv2

    size = cfg.image_size
    if rng.random() < 0.3 or not occupancy.any():
        return np.ones((size, size), bool)
    rows, cols = np.nonzero(occupancy)
    points = np.stack([cols, rows], axis=1).astype(np.float32)
    (cx, cy), (w, h), angle = cv2.minAreaRect(points)
    angle += float(rng.uniform(-15, 15))
    w, h = (
        max(w, h) * 1.5 + rng.uniform(20, 160) * cfg.scale,
        max(w, h) * 1.5 + rng.uniform(20, 160) * cfg.scale,
    )
    shift = rng.uniform(-0.25, 0.25, 2) * size
    box = cv2.boxPoints(((cx + shift[0], cy + shift[1]), (w, h), angle))
    table = np.zeros((size, size), np.uint8)
    cv2.fillConvexPoly(table, np.rint(box).astype(np.int32), 1)
    return (table > 0) | (occupancy != 0)


def _render_tabletop(cfg: SynthConfig, rng, objects, walls, occupancy):
    """Domain-randomised rendering (``style="tabletop"``, :class:`SynthConfig`)."""
    import cv2

    size = cfg.image_size
    table = _tabletop_region(cfg, rng, occupancy)
    bright = rng.random() < 0.5  # white tables as in Cornell, or any colour
    table_colour = rng.uniform(190, 250, 3) if bright else rng.uniform(40, 230, 3)
    floor_colour = rng.uniform(20, 110, 3)
    img = np.where(table[..., None], table_colour, floor_colour).astype(np.float32)
    img += (_texture(rng, size, rng.uniform(2, 14)) * np.where(table, 1.0, 2.0))[..., None]
    for _ in range(int(rng.integers(0, 4))):  # flat distractors: paper, stickers, stains
        stamp = np.zeros((size, size), np.uint8)
        centre = tuple(int(v) for v in rng.uniform(0, size, 2))
        axes = tuple(int(v) for v in rng.uniform(5, 40, 2) * cfg.scale)
        cv2.ellipse(stamp, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        flat = (stamp > 0) & table & (occupancy == 0)
        img[flat] = img[flat] * 0.5 + rng.uniform(0, 255, 3) * 0.5
    depth = np.where(table, cfg.camera_height_m, cfg.camera_height_m + 0.3).astype(np.float32)
    shade = np.zeros((size, size), np.float32)
    offset = tuple(rng.uniform(-6, 6, 2) * cfg.scale)
    for _, _, parts in objects:
        _draw_parts(shade, parts, offset, 1.0)
    for x0, y0, x1, y1 in walls:
        shade[y0:y1, x0:x1] = 1.0
    sigma = float(rng.uniform(1, 6) * cfg.scale)
    shade = cv2.GaussianBlur(shade, (0, 0), sigma)
    img *= (1.0 - float(rng.uniform(0.15, 0.45)) * shade)[..., None]
    for x0, y0, x1, y1 in walls:
        img[y0:y1, x0:x1] = rng.uniform(120, 240, 3) + _texture(rng, size, 6)[y0:y1, x0:x1, None]
        depth[y0:y1, x0:x1] = cfg.camera_height_m - 0.12
    for obj_id, _, _parts in objects:
        inside = occupancy == obj_id
        colours = rng.uniform(0, 255, (2, 3)).astype(np.float32)
        mix = np.clip(_texture(rng, size, 1.0)[inside] * rng.uniform(0.2, 1.5) + 0.5, 0, 1)
        img[inside] = colours[0] * (1 - mix[:, None]) + colours[1] * mix[:, None]
        depth[inside] = cfg.camera_height_m - rng.uniform(0.02, 0.08)
    ramp = np.linspace(-1, 1, size, dtype=np.float32)
    gx, gy = rng.uniform(-0.35, 0.35, 2)
    vignette = 1 - rng.uniform(0, 0.3) * (ramp[None, :] ** 2 + ramp[:, None] ** 2) / 2
    img *= ((1 + gx * ramp[None, :] + gy * ramp[:, None]) * vignette).clip(0.3, 1.7)[..., None]
    img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.3, 1.5)))
    img += rng.normal(0, rng.uniform(1, 8), img.shape).astype(np.float32)
    depth += rng.normal(0, 0.001, depth.shape).astype(np.float32)
    return np.clip(img, 0, 255).astype(np.uint8), depth


def generate_scene(
    seed: int, cfg: SynthConfig = SynthConfig(), image_id: str | None = None
) -> Sample:
    """One synthetic scene (module docstring): a ``Sample`` with directional rectangles."""
    rng = np.random.default_rng(int(seed))
    walls, objects, occupancy = layout_scene(cfg, rng)
    label, rects = _label_scene(cfg, objects, occupancy)
    render = _render_tabletop if cfg.style == "tabletop" else _render
    image, depth = render(cfg, rng, objects, walls, occupancy)
    mask = np.where(occupancy > 0, occupancy, 0).astype(np.int32)
    return Sample(
        image_id=image_id or f"synth_{int(seed)}",
        image=image,
        rectangles=rects,
        depth=depth,
        mask=mask,
        directional=True,
        label=label,
        object_id=None,
        source=f"synth seed {int(seed)}",
    )


class SynthDataset:
    """``num`` synthetic scenes generated in memory; scene ``i`` uses ``scene_seed(seed, i)``.

    Ground truth (directional rectangles) is computed once per scene and cached.
    Image ids are ``synth_<seed>_<i:06d>``.
    """

    name = "synth"

    def __init__(self, num: int, seed: int = 0, cfg: SynthConfig | None = None) -> None:
        if int(num) < 1:
            raise ValueError(f"a synthetic dataset needs at least one scene, got {num}")
        self.num, self.seed, self.cfg = int(num), int(seed), cfg or SynthConfig()
        self.image_ids = [f"synth_{self.seed}_{i:06d}" for i in range(self.num)]
        self.num_dropped_rectangles = 0
        self._truth: dict[str, GroundTruth] = {}

    def __len__(self) -> int:
        return self.num

    def __getitem__(self, index: int) -> Sample:
        if not -self.num <= index < self.num:
            raise IndexError(f"scene {index} of a synthetic dataset of {self.num}")
        index %= self.num
        sample = generate_scene(scene_seed(self.seed, index), self.cfg, self.image_ids[index])
        self._truth.setdefault(sample.image_id, GroundTruth(sample.rectangles, True))
        return sample

    def cache_key(self, index: int) -> str:
        """The scene's seed and every generation setting (scenes are deterministic)."""
        return f"synth|{scene_seed(self.seed, index)}|{self.cfg!r}"

    @property
    def gripper_base_px(self) -> float:
        """The labeller's triangle base ``d`` at this scene size (:meth:`SynthConfig.gripper_px`)."""
        return float(self.cfg.gripper_px().base_px)

    def object_id(self, image_id: str) -> str:
        """Every scene holds its own random objects: the object id is the image id."""
        return image_id

    def ground_truth(self, image_id: str) -> GroundTruth:
        if image_id not in self._truth:
            self[self.image_ids.index(image_id)]
        return self._truth[image_id]


def open_synth_spec(path: str, cfg: SynthConfig | None = None) -> SynthDataset:
    """``N``, ``N:SEED``, ``N:SEED:SIZE`` or ``N:SEED:SIZE:STYLE`` (the part of ``synth:...``
    after the colon; STYLE one of :data:`STYLES`)."""
    fields = path.split(":")
    style = None
    if len(fields) == 4 and fields[3] in STYLES:
        style = fields.pop()
    try:
        values = [int(v) for v in fields]
    except ValueError:
        raise ValueError(
            f"synthetic dataset spec 'synth:{path}' must be synth:N, synth:N:SEED, "
            f"synth:N:SEED:SIZE or synth:N:SEED:SIZE:STYLE with integers and STYLE in {STYLES}"
        ) from None
    if not 1 <= len(values) <= 3:
        raise ValueError(f"synthetic dataset spec 'synth:{path}' has too many fields")
    cfg = cfg or SynthConfig()
    if style is not None:
        cfg = replace(cfg, style=style)
    if len(values) == 3:
        cfg = replace(cfg, image_size=values[2])
    return SynthDataset(values[0], values[1] if len(values) > 1 else 0, cfg)
