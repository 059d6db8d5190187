"""MuJoCo, imported with a headless OpenGL backend chosen first.

MuJoCo fixes its OpenGL backend when it is imported (``MUJOCO_GL``), so every module of
:mod:`sgdn.sim` gets ``mujoco`` from :func:`import_mujoco`, which picks EGL (Mesa's software
EGL works on machines without a GPU), else OSMesa, unless ``MUJOCO_GL`` is already set, and
says what to install when neither library is there.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from types import ModuleType

from sgdn.extras import check_installed, require

GL_LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa"}  # MUJOCO_GL value -> shared library name
INSTALL_HINT = (
    "install Debian's libegl1 and libgl1-mesa-dri (EGL) or libosmesa6 (OSMesa), e.g. "
    "'apt-get install libegl1 libgl1-mesa-dri', or set MUJOCO_GL to a backend that works here"
)


class RenderingUnavailable(RuntimeError):
    """No headless OpenGL backend could be found or started for MuJoCo's renderer."""


def choose_gl_backend(environ: dict | None = None, find_library=ctypes.util.find_library) -> str:
    """The ``MUJOCO_GL`` value to use: the user's own, else ``egl``, else ``osmesa``.

    Raises :class:`RenderingUnavailable` naming the packages to install when neither
    ``libEGL`` nor ``libOSMesa`` can be found.
    """
    environ = os.environ if environ is None else environ
    chosen = environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        return chosen
    for backend, library in GL_LIBRARIES.items():
        if find_library(library):
            return backend
    raise RenderingUnavailable(
        "sgdn.sim renders offscreen with MuJoCo and needs libEGL or libOSMesa, "
        f"and neither was found; {INSTALL_HINT}"
    )


def import_mujoco() -> ModuleType:
    """``mujoco``, imported after ``MUJOCO_GL`` (and PyOpenGL's platform) were set."""
    if "mujoco" not in sys.modules:
        check_installed("sim", "mujoco")
        backend = choose_gl_backend()
        os.environ["MUJOCO_GL"] = backend
        if backend in GL_LIBRARIES:
            os.environ.setdefault("PYOPENGL_PLATFORM", backend)
    return require("sim", "mujoco")
