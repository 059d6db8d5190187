"""Optional dependencies: the one home of "this needs an extra".

``pip install sgdn`` is the core: detection, training and evaluation. The rest comes in extras
(``pip install 'sgdn[serve,sim]'``), each named in pyproject.toml:

* ``serve``: the grasp service and the labelling app (fastapi, uvicorn, httpx, ...);
* ``sim``: simulated grasp trials and their videos (mujoco, imageio-ffmpeg);
* ``export``: ONNX export, int8 quantisation and ONNX Runtime inference (onnx, onnxscript,
  onnxruntime);
* ``tensorboard``: TensorBoard events of a training run (metrics.csv and curves.png are
  written without it);
* ``dev``: the test tools and every extra above.

Code that needs such a module imports it through :func:`require`, at the line where it is used,
never at the top of a core module: ``import sgdn`` and the core commands work without any extra.
"""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

EXTRAS = ("serve", "sim", "export", "tensorboard", "all", "dev")
"""The optional-dependency groups of pyproject.toml."""


def _check_extra(extra: str) -> None:
    if extra not in EXTRAS:
        raise ValueError(f"unknown extra {extra!r}; the extras are {', '.join(EXTRAS)}")


class MissingExtra(ImportError):
    """An optional dependency is not installed; the message names the extra that brings it.

    The CLI prints it on one line and exits with code 2 (no traceback)."""

    def __init__(self, extra: str, module: str) -> None:
        self.extra = extra
        super().__init__(
            f"needs the {extra} extra: pip install 'sgdn[{extra}]' ({module} is not installed)",
            name=module,
        )


def require(extra: str, module: str) -> ModuleType:
    """``module`` imported, or :class:`MissingExtra` naming ``extra`` when it is not installed.

    Only a missing module becomes ``MissingExtra``: an installed package that fails to import
    (a missing system library, say) raises its own error.

    >>> require("serve", "fastapi").__name__  # doctest: +SKIP
    'fastapi'
    """
    _check_extra(extra)
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as error:
        top = module.split(".")[0]
        if error.name is None or error.name.split(".")[0] != top:
            raise  # the module is there but one of its own imports is missing
        raise MissingExtra(extra, module) from error


def check_installed(extra: str, module: str) -> None:
    """:class:`MissingExtra` naming ``extra`` when ``module`` is not installed, without
    importing it (for a module whose import must wait: MuJoCo reads ``MUJOCO_GL`` then)."""
    _check_extra(extra)
    if importlib.util.find_spec(module) is None:  # also None for a module blocked in sys.modules
        raise MissingExtra(extra, module)
