"""Table scenes for MuJoCo, laid out by the synthetic generator (:mod:`sgdn.data.synth`).

A scene is the generator's layout (walls along a border; bars, boxes, discs, L and T shapes
and mugs, some pushed against walls or each other) turned into bodies: every pixel of the
layout maps to the table plane at :attr:`SimSettings.pixels_per_metre`, so the camera sees
the scene the generator would draw, in perspective. Heights, masses and frictions are drawn
from the seeded ranges of :class:`~sgdn.sim.settings.SceneSettings`; "all" scenes add a few
loose clutter pieces. The table texture and object colours are the generator's.

Pixel ``(x, y)`` (column, row) maps to world ``((x - c) / ppm, -(y - c) / ppm)`` with
``c = (size - 1) / 2``; a part's on-screen angle ``a`` (counter-clockwise) is its yaw.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sgdn.data.labeller import OBSTACLE
from sgdn.data.synth import Part, SynthConfig, layout_scene, object_colour, table_image
from sgdn.sim.gripper import PALM, gripper_xml
from sgdn.sim.settings import SimSettings

CLUTTER_KIND = "clutter"
TABLE_TEXTURE = "table.png"
VIEW_CAMERA = "view"  # an oblique camera for videos
TOP_CAMERA = "top"  # the fixed top-down RGB-D camera the policies see through


@dataclass(frozen=True)
class SceneObject:
    """One loose body on the table; ``mask_id`` is its value in the segmentation mask
    (0 for clutter, which the oracle treats as an obstacle like the walls)."""

    name: str
    kind: str
    mask_id: int
    height_m: float
    mass_kg: float
    friction: float


@dataclass(frozen=True)
class Scene:
    """A scene ready to compile: MJCF text, its assets, and what it holds."""

    seed: int
    kind: str
    xml: str
    assets: dict[str, bytes]
    objects: tuple[SceneObject, ...]
    num_walls: int

    def object_kind(self, mask_id: int) -> str:
        """The kind of the object with segmentation value ``mask_id`` (``"table"`` for 0)."""
        for obj in self.objects:
            if obj.mask_id == mask_id and mask_id > 0:
                return obj.kind
        return "table"


def synth_config(settings: SimSettings) -> SynthConfig:
    """The generator's settings for the scene kind (image size = the camera's)."""
    cfg = SynthConfig(image_size=settings.camera.image_size)
    kind = settings.scene.kind
    if kind == "single":
        return replace(cfg, min_objects=1, max_objects=1)
    if kind == "one-way":  # an object pushed against a wall; the runner keeps the
        return replace(cfg, min_objects=1, max_objects=1, wall_prob=1.0, near_prob=1.0)  # one-way
    return cfg


class _Mapper:
    """Pixels of the layout to metres on the table (module doc)."""

    def __init__(self, settings: SimSettings) -> None:
        self.ppm = settings.pixels_per_metre
        self.centre = (settings.camera.image_size - 1) / 2.0

    def point(self, x: float, y: float) -> tuple[float, float]:
        return ((x - self.centre) / self.ppm, -(y - self.centre) / self.ppm)

    def length(self, pixels: float) -> float:
        return pixels / self.ppm


def _fmt(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def _part_geom(part: Part, mapper: _Mapper, origin, height: float, extra: str) -> tuple[str, float]:
    """MJCF geom of one part relative to the body at ``origin``, and its volume."""
    x, y = mapper.point(part.x, part.y)
    pos = _fmt(x - origin[0], y - origin[1], 0.0)
    if part.kind == "bar":
        hx, hy = mapper.length(part.length) / 2, mapper.length(part.thickness) / 2
        size = _fmt(hx, hy, height / 2)
        geom = f'<geom type="box" pos="{pos}" size="{size}" euler="0 0 {part.angle:.6g}" {extra}'
        return geom, 8 * hx * hy * height / 2
    radius = mapper.length(part.radius)
    geom = f'<geom type="cylinder" pos="{pos}" size="{_fmt(radius, height / 2)}" {extra}'
    return geom, math.pi * radius**2 * height


def _body_xml(name: str, parts: list[Part], mapper: _Mapper, props: dict) -> str:
    centres = np.array([mapper.point(p.x, p.y) for p in parts])
    origin = centres.mean(axis=0)
    rgba = _fmt(*(props["colour"] / 255.0), 1.0)
    extra = f'rgba="{rgba}" friction="{props["friction"]:.4g} 0.005 0.0001"'
    geoms = [_part_geom(p, mapper, origin, props["height"], extra) for p in parts]
    total = sum(volume for _, volume in geoms) or 1.0
    body = "".join(f'{g} mass="{props["mass"] * v / total:.6g}"/>' for g, v in geoms)
    pos = _fmt(origin[0], origin[1], props["height"] / 2)
    return f'<body name="{name}" pos="{pos}"><freejoint/>{body}</body>'


def _object_props(settings: SimSettings, rng: np.random.Generator, table_mean) -> dict:
    scene = settings.scene
    return {
        "height": float(rng.uniform(*scene.object_height_m)),
        "mass": float(rng.uniform(*scene.mass_kg)),
        "friction": float(rng.uniform(*scene.friction)),
        "colour": object_colour(table_mean, rng),
    }


def _clutter_parts(cfg: SynthConfig, occupancy: np.ndarray, rng, count: int) -> list[Part]:
    """Small square pieces on free table, clear of everything by the generator's gap."""
    import cv2

    pieces = []
    for _ in range(count):
        side = float(rng.uniform(8, 14) * cfg.scale)
        grown = cv2.dilate((occupancy != 0).astype(np.uint8), np.ones((9, 9), np.uint8))
        x, y = rng.uniform(side, cfg.image_size - side, 2)
        r0, r1 = int(y - side), int(y + side) + 1
        c0, c1 = int(x - side), int(x + side) + 1
        if grown[r0:r1, c0:c1].any():
            continue
        occupancy[r0:r1, c0:c1] = OBSTACLE
        angle = float(rng.uniform(0, math.pi))
        pieces.append(Part("bar", float(x), float(y), angle, side, side))
    return pieces


def _wall_xml(index: int, box, mapper: _Mapper, height: float, colour) -> str:
    x0, y0, x1, y1 = box  # pixel index ranges [x0, x1) x [y0, y1)
    (ax, ay), (bx, by) = mapper.point(x0 - 0.5, y0 - 0.5), mapper.point(x1 - 0.5, y1 - 0.5)
    pos = _fmt((ax + bx) / 2, (ay + by) / 2, height / 2)
    size = _fmt(abs(bx - ax) / 2, abs(by - ay) / 2, height / 2)
    rgba = _fmt(*(colour / 255.0), 1.0)
    return f'<geom name="wall{index}" type="box" pos="{pos}" size="{size}" rgba="{rgba}"/>'


def _table_png(texture: np.ndarray) -> bytes:
    import cv2

    rgb = np.clip(texture, 0, 255).astype(np.uint8)
    ok, data = cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))
    if not ok:
        raise ValueError("could not encode the table texture as PNG")
    return data.tobytes()


def _layout_bodies(settings, cfg, layout, occupancy, rng, table_mean):
    """Bodies (MJCF) and :class:`SceneObject` records of the layout's objects and clutter."""
    mapper = _Mapper(settings)
    bodies, objects = [], []
    for mask_id, kind, parts in layout:
        props = _object_props(settings, rng, table_mean)
        bodies.append(_body_xml(f"object{mask_id}", parts, mapper, props))
        objects.append(SceneObject(f"object{mask_id}", kind, mask_id, *_physical(props)))
    count = int(rng.integers(0, settings.scene.max_clutter + 1))
    if settings.scene.kind != "all":
        count = 0
    for index, part in enumerate(_clutter_parts(cfg, occupancy, rng, count)):
        props = _object_props(settings, rng, table_mean)
        props.update(height=float(rng.uniform(0.01, 0.025)), mass=float(rng.uniform(0.01, 0.03)))
        bodies.append(_body_xml(f"clutter{index}", [part], mapper, props))
        objects.append(SceneObject(f"clutter{index}", CLUTTER_KIND, 0, *_physical(props)))
    return bodies, objects


def _physical(props: dict) -> tuple[float, float, float]:
    return props["height"], props["mass"], props["friction"]


def build_scene(seed: int, settings: SimSettings) -> Scene:
    """The scene of ``seed`` (deterministic): layout, texture, bodies, camera, gripper."""
    rng = np.random.default_rng(int(seed))
    cfg = synth_config(settings)
    walls, layout, occupancy = layout_scene(cfg, rng)
    texture = table_image(cfg, rng)
    table_mean = texture.reshape(-1, 3).mean(axis=0)
    bodies, objects = _layout_bodies(settings, cfg, layout, occupancy, rng, table_mean)
    wall_colour = rng.uniform(150, 230, 3)
    height, mapper = settings.scene.wall_height_m, _Mapper(settings)
    statics = [_wall_xml(i, box, mapper, height, wall_colour) for i, box in enumerate(walls)]
    light = rng.uniform(-0.08, 0.08, 2)  # the shadow falls a few pixels aside, as generated
    scene = assemble_scene(settings, "".join(statics + bodies), objects, texture, light)
    return replace(scene, seed=int(seed), num_walls=len(walls))


def assemble_scene(
    settings: SimSettings,
    content: str,
    objects: list[SceneObject],
    texture: np.ndarray | None = None,
    light_tilt=(0.0, 0.0),
) -> Scene:
    """A scene from MJCF ``content`` (walls and bodies named as ``objects``) on a table with
    ``texture`` (``float [H, W, 3]`` RGB 0-255; plain grey when None): :func:`build_scene`'s
    last step, and the way to hand-make a scene."""
    if texture is None:
        size = settings.camera.image_size
        texture = np.full((size, size, 3), 128.0, np.float32)
    return Scene(
        seed=0,
        kind=settings.scene.kind,
        xml=scene_xml(settings, content, light_tilt),
        assets={TABLE_TEXTURE: _table_png(texture)},
        objects=tuple(objects),
        num_walls=0,
    )


def scene_xml(settings: SimSettings, content: str, light_tilt) -> str:
    """The MJCF document: physics options, lights, the textured table, both cameras,
    ``content`` (walls and bodies) and the gripper."""
    size = settings.camera.image_size
    fy = settings.intrinsics[1]
    fovy = math.degrees(2 * math.atan(size / 2 / fy))
    half = size / 2 / settings.pixels_per_metre
    gripper = gripper_xml(settings.gripper)
    height = settings.camera.height_m
    return f"""<mujoco model="sgdn-sim">
<compiler angle="radian"/>
<option timestep="{settings.trial.timestep_s}" cone="elliptic" impratio="10"
        integrator="implicitfast"/>
<visual>
  <global offwidth="{max(size, 320)}" offheight="{max(size, 240)}"/>
  <headlight ambient="0.75 0.75 0.75" diffuse="0 0 0" specular="0 0 0"/>
  <quality shadowsize="1024"/>
</visual>
<asset>
  <texture name="table" type="2d" file="{TABLE_TEXTURE}"/>
  <material name="table" texture="table" texrepeat="1 1" specular="0" shininess="0"
            reflectance="0"/>
</asset>
<default><geom solref="0.004 1" solimp="0.95 0.99 0.001"/></default>
<worldbody>
  <light directional="true" castshadow="true" pos="0 0 2" dir="{_fmt(*light_tilt, -1.0)}"
         ambient="0 0 0" diffuse="0.25 0.25 0.25" specular="0 0 0"/>
  <geom name="table" type="plane" size="{_fmt(half, half, 0.05)}" material="table"
        friction="0.8 0.005 0.0001"/>
  <camera name="{TOP_CAMERA}" pos="0 0 {height}" xyaxes="1 0 0 0 1 0" fovy="{fovy:.8g}"/>
  <camera name="{VIEW_CAMERA}" pos="0.32 -0.32 0.3" mode="targetbody" target="{PALM}" fovy="50"/>
  {_tray_xml(half, settings.scene.wall_height_m) if settings.scene.tray else ""}
  {content}
  {gripper["worldbody"]}
</worldbody>
<actuator>{gripper["actuator"]}</actuator>
<equality>{gripper["equality"]}</equality>
<contact>{gripper["contact"]}</contact>
</mujoco>"""


def _tray_xml(half: float, height: float, thickness: float = 0.02) -> str:
    """Four walls just outside the camera's view at the table (invisible to it: perspective
    pushes their tops outwards), so that a finger outside the image is blocked, as the
    synthetic labels assume."""
    walls = []
    for index, (x, y, sx, sy) in enumerate(
        [
            (half + thickness, 0.0, thickness, half + 2 * thickness),
            (-half - thickness, 0.0, thickness, half + 2 * thickness),
            (0.0, half + thickness, half + 2 * thickness, thickness),
            (0.0, -half - thickness, half + 2 * thickness, thickness),
        ]
    ):
        pos, size = _fmt(x, y, height / 2), _fmt(sx, sy, height / 2)
        walls.append(
            f'<geom name="tray{index}" type="box" pos="{pos}" size="{size}" rgba="0.5 0.5 0.5 1"/>'
        )
    return "".join(walls)


def camera_to_world(settings: SimSettings) -> np.ndarray:
    """The ``4 x 4`` transform from the top camera's OpenCV frame (x right, y down, z forward)
    to the world (z up): the camera looks down with image rows along world ``-y``."""
    transform = np.eye(4)
    transform[:3, :3] = np.diag([1.0, -1.0, -1.0])
    transform[2, 3] = settings.camera.height_m
    return transform
