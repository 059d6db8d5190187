"""A compiled scene: MuJoCo model and state, the ids a trial needs, contacts, and camera images.

Images follow the package's conventions: ``rgb`` is ``uint8 [H, W, 3]``, ``depth`` is
``float32 [H, W]`` metres along the optical axis, ``mask`` is ``int32 [H, W]`` with each
object's ``mask_id`` (0 for table, walls and clutter). Row 0 is the top of the image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sgdn.sim.backend import import_mujoco
from sgdn.sim.gripper import GRIPPER_GROUP, PALM, SIDES, WRIST
from sgdn.sim.render import OffscreenCamera
from sgdn.sim.scene import TOP_CAMERA, Scene, camera_to_world
from sgdn.sim.settings import SimSettings

mujoco = import_mujoco()


@dataclass(frozen=True)
class CameraImages:
    """What the top camera sees; ``mask`` is ground truth, for the oracle only."""

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray


class World:
    """The physics of one :class:`~sgdn.sim.scene.Scene` (compiled once per trial)."""

    def __init__(self, scene: Scene, settings: SimSettings) -> None:
        self.scene, self.settings = scene, settings
        self.model = mujoco.MjModel.from_xml_string(scene.xml, dict(scene.assets))
        self.data = mujoco.MjData(self.model)
        name = self._id
        self.wrist_mocap = int(self.model.body_mocapid[name(mujoco.mjtObj.mjOBJ_BODY, WRIST)])
        self.palm_qpos = int(
            self.model.jnt_qposadr[name(mujoco.mjtObj.mjOBJ_JOINT, f"{PALM}_free")]
        )
        self.palm_dof = int(self.model.jnt_dofadr[name(mujoco.mjtObj.mjOBJ_JOINT, f"{PALM}_free")])
        joints = [name(mujoco.mjtObj.mjOBJ_JOINT, f"{side}_slide") for side in SIDES]
        self.slide_qpos = [int(self.model.jnt_qposadr[j]) for j in joints]
        self.servos = [name(mujoco.mjtObj.mjOBJ_ACTUATOR, f"{side}_servo") for side in SIDES]
        self.object_bodies = [name(mujoco.mjtObj.mjOBJ_BODY, o.name) for o in scene.objects]
        self._geom_owner = self._owners()
        self._top: OffscreenCamera | None = None
        self._frames: OffscreenCamera | None = None
        mujoco.mj_forward(self.model, self.data)

    def _id(self, kind, name: str) -> int:
        index = mujoco.mj_name2id(self.model, kind, name)
        if index < 0:
            raise ValueError(f"the simulated scene has no {kind.name[6:].lower()} named {name!r}")
        return index

    def _owners(self) -> np.ndarray:
        """Per geom: -1 scene (table, walls), 0 = apex side, 1 = base side, 2 = palm,
        ``10 + k`` = scene object ``k``."""
        body = self.model.geom_bodyid
        owner = np.full(self.model.ngeom, -1, np.int64)
        for side_index, side in enumerate(SIDES):
            owner[body == self._id(mujoco.mjtObj.mjOBJ_BODY, side)] = side_index
        owner[body == self._id(mujoco.mjtObj.mjOBJ_BODY, PALM)] = 2
        for k, body_id in enumerate(self.object_bodies):
            owner[body == body_id] = 10 + k
        return owner

    # -- state ---------------------------------------------------------------------------

    def object_positions(self) -> np.ndarray:
        """``(N, 3)`` world positions of the scene objects' bodies."""
        return self.data.xpos[self.object_bodies].copy()

    def object_speeds(self) -> np.ndarray:
        """``(N,)`` linear speeds (m/s) of the scene objects (free joints: dof 0-2)."""
        speeds = []
        for body in self.object_bodies:
            dof = int(self.model.body_dofadr[body])
            speeds.append(float(np.linalg.norm(self.data.qvel[dof : dof + 3])))
        return np.array(speeds)

    def slide_positions(self) -> tuple[float, float]:
        return tuple(float(self.data.qpos[a]) for a in self.slide_qpos)  # type: ignore[return-value]

    def gripper_contacts(self) -> list[tuple[int, int, float]]:
        """Contacts touching the gripper: ``(gripper part, other owner, distance)`` with parts
        0 apex side, 1 base side, 2 palm, and other owners as in :meth:`_owners`."""
        found = []
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            a, b = self._geom_owner[contact.geom1], self._geom_owner[contact.geom2]
            if a in (0, 1, 2) and b not in (0, 1, 2):
                found.append((int(a), int(b), float(contact.dist)))
            elif b in (0, 1, 2) and a not in (0, 1, 2):
                found.append((int(b), int(a), float(contact.dist)))
        return found

    def step(self, count: int = 1) -> None:
        mujoco.mj_step(self.model, self.data, nstep=int(count))

    # -- cameras -------------------------------------------------------------------------

    def top_images(self) -> CameraImages:
        """RGB, depth and mask of the top camera, with the gripper hidden."""
        if self._top is None:
            size = self.settings.camera.image_size
            self._top = OffscreenCamera(self.model, size, size)
        hidden = (GRIPPER_GROUP,)
        rgb = self._top.rgb(self.data, TOP_CAMERA, hidden)
        depth, geoms = self._top.depth_and_segmentation(self.data, TOP_CAMERA, hidden)
        return CameraImages(rgb, depth, self._mask(geoms))

    def _mask(self, geoms: np.ndarray) -> np.ndarray:
        mask_of_owner = {10 + k: o.mask_id for k, o in enumerate(self.scene.objects)}
        lookup = np.array([mask_of_owner.get(int(o), 0) for o in self._geom_owner], np.int32)
        return np.where(geoms >= 0, lookup[np.maximum(geoms, 0)], 0).astype(np.int32)

    def frame(self, camera: str, size: tuple[int, int] = (240, 320)) -> np.ndarray:
        """An RGB picture with the gripper visible, for videos (``size`` = rows, columns)."""
        if self._frames is None or (self._frames.height, self._frames.width) != size:
            self._frames = OffscreenCamera(self.model, *size)
        return self._frames.rgb(self.data, camera)

    def camera_to_world(self) -> np.ndarray:
        return camera_to_world(self.settings)

    def close(self) -> None:
        for camera in (self._top, self._frames):
            if camera is not None:
                camera.close()
        self._top = self._frames = None
