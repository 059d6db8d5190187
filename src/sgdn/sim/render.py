"""Offscreen pictures of a MuJoCo model through one OpenGL context per process.

``mujoco.Renderer`` opens a new OpenGL context for every model, which costs a few tenths of
a second on a software (Mesa) renderer; trials compile a new model each, so this camera
keeps one context per process and makes only the model's render context per world.

Outputs: ``rgb`` ``uint8 [H, W, 3]`` with row 0 at the top; ``depth`` ``float32 [H, W]`` in
metres along the camera's optical axis; ``segmentation`` ``int32 [H, W]`` of geom ids
(-1 where no geom is seen).
"""

from __future__ import annotations

import os

import numpy as np

from sgdn.sim.backend import INSTALL_HINT, RenderingUnavailable, import_mujoco

mujoco = import_mujoco()

_CONTEXT: dict[str, object] = {}  # the process's OpenGL context and its size
LLVM_FIRST = ("triton",)  # libraries with their own LLVM that must load before Mesa's


def load_llvm_libraries_first() -> None:
    """Import the packages that bundle their own LLVM (PyTorch's ``triton``) before an OpenGL
    context loads Mesa's: the other order crashed (segmentation fault) when ``triton`` was
    imported after a software-rendered context existed, e.g. by ``torchvision.ops``."""
    import importlib
    import importlib.util

    for name in LLVM_FIRST:
        if importlib.util.find_spec(name) is not None:
            importlib.import_module(name)


def _gl_context(width: int, height: int):
    context = _CONTEXT.get("gl")
    if context is None or _CONTEXT["size"] < (width, height):
        load_llvm_libraries_first()
        try:
            context = mujoco.GLContext(max(width, 320), max(height, 320))
        except Exception as error:  # EGL/OSMesa raise assorted types; all mean "no GL here"
            backend = os.environ.get("MUJOCO_GL", "?")
            raise RenderingUnavailable(
                f"MuJoCo could not open an offscreen OpenGL context with MUJOCO_GL={backend} "
                f"({type(error).__name__}: {error}); {INSTALL_HINT}"
            ) from error
        _CONTEXT.update(gl=context, size=(max(width, 320), max(height, 320)))
    context.make_current()
    return context


class OffscreenCamera:
    """Renders one model's named cameras at ``height x width`` pixels."""

    def __init__(self, model, height: int, width: int) -> None:
        self.model, self.height, self.width = model, int(height), int(width)
        _gl_context(self.width, self.height)
        self._context = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_50.value)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._context)
        self._context.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._rect = mujoco.MjrRect(0, 0, self.width, self.height)

    def _update(self, data, camera: str, hidden_groups: tuple[int, ...]) -> None:
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        if cam.fixedcamid < 0:
            raise ValueError(f"the simulated scene has no camera named {camera!r}")
        option = mujoco.MjvOption()
        option.geomgroup[:] = 1
        for group in hidden_groups:
            option.geomgroup[group] = 0
        catmask = mujoco.mjtCatBit.mjCAT_ALL.value
        mujoco.mjv_updateScene(self.model, data, option, None, cam, catmask, self._scene)

    def rgb(self, data, camera: str, hidden_groups=()) -> np.ndarray:
        """Colour (module doc), anti-aliased."""
        _gl_context(self.width, self.height)
        self._update(data, camera, tuple(hidden_groups))
        mujoco.mjr_render(self._rect, self._scene, self._context)
        rgb = np.empty((self.height, self.width, 3), np.uint8)
        mujoco.mjr_readPixels(rgb, None, self._rect, self._context)
        return np.flipud(rgb).copy()

    def depth_and_segmentation(self, data, camera: str, hidden_groups=()):
        """Metric depth and the geom id seen at each pixel (-1 for none), from one render
        with flat id colours (so edge pixels are not blended into a depth between two
        surfaces)."""
        _gl_context(self.width, self.height)
        self._update(data, camera, tuple(hidden_groups))
        flags = self._scene.flags
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = True
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = True
        mujoco.mjr_render(self._rect, self._scene, self._context)
        flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = False
        flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = False
        colour = np.empty((self.height, self.width, 3), np.uint8)
        raw = np.empty((self.height, self.width), np.float32)
        mujoco.mjr_readPixels(colour, raw, self._rect, self._context)
        code = colour.astype(np.int64) @ np.array([1, 1 << 8, 1 << 16])
        lookup = np.full(self._scene.ngeom + 1, -1, np.int32)
        for geom in self._scene.geoms[: self._scene.ngeom]:
            if geom.segid >= 0 and geom.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lookup[geom.segid + 1] = geom.objid
        geoms = lookup[np.clip(code, 0, self._scene.ngeom)]
        return np.flipud(self._metric_depth(raw)).copy(), np.flipud(geoms).copy()

    def _metric_depth(self, raw: np.ndarray) -> np.ndarray:
        """Reversed-Z depth buffer values to metres (MuJoCo's perspective projection)."""
        extent = self.model.stat.extent
        znear = np.float32(self.model.vis.map.znear * extent)
        zfar = np.float32(self.model.vis.map.zfar * extent)
        c_coef = -(zfar + znear) / (zfar - znear)
        d_coef = -(np.float32(2) * zfar * znear) / (zfar - znear)
        c_coef = np.float32(-0.5) * c_coef - np.float32(0.5)
        d_coef = np.float32(-0.5) * d_coef
        return (d_coef / (raw.astype(np.float64) + c_coef)).astype(np.float32)

    def close(self) -> None:
        if self._context is not None:
            _gl_context(self.width, self.height)
            self._context.free()
            self._context = None
