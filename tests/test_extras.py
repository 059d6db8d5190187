"""The install: a light core, extras named by the commands that need them.

``pip install sgdn`` must detect, evaluate and train with none of the extras' packages; a
command whose extra is missing says which one to install, on one line, with exit code 2. The
missing packages are simulated in a subprocess (``sys.modules[name] = None`` makes an import
fail as for a package that is not installed).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from sgdn.extras import EXTRAS, MissingExtra, check_installed, require

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
# what no core path may import: the extras' packages (torch.utils.tensorboard imports the last)
BLOCKED = ["mujoco", "fastapi", "uvicorn", "starlette", "httpx", "onnx", "onnxruntime",
           "onnxscript", "imageio", "imageio_ffmpeg", "tensorboard"]  # fmt: skip
CORE_ONLY = f"import sys\nfor name in {BLOCKED!r}:\n    sys.modules[name] = None\n"


def _run_core_only(code: str, timeout: float = 240) -> subprocess.CompletedProcess:
    """``code`` run by a Python in which none of :data:`BLOCKED` can be imported."""
    return subprocess.run(
        [sys.executable, "-c", CORE_ONLY + code],
        capture_output=True, text=True, timeout=timeout, cwd=ROOT, env=os.environ.copy(),
    )  # fmt: skip


def _requirement_name(requirement: str) -> str:
    return re.split(r"[\s<>=!~;\[]", requirement, maxsplit=1)[0].lower()


def test_core_dependencies_leave_the_extras_out_and_pin_no_torch():
    core = PYPROJECT["project"]["dependencies"]
    names = {_requirement_name(r) for r in core}
    assert {"torch", "torchvision", "numpy", "timm"} <= names
    heavy = {"mujoco", "fastapi", "uvicorn", "onnx", "onnxruntime", "onnxscript", "tensorboard"}
    assert not names & heavy, f"core dependencies {sorted(names & heavy)}: move them to an extra"
    for requirement in core:
        if _requirement_name(requirement) in ("torch", "torchvision"):
            assert "==" not in requirement and ">=" in requirement, requirement


def test_extras_are_the_ones_the_messages_name_and_dev_has_them_all():
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert set(extras) == set(EXTRAS)
    assert {"mujoco", "imageio-ffmpeg"} <= {_requirement_name(r) for r in extras["sim"]}
    assert {"fastapi", "uvicorn", "httpx"} <= {_requirement_name(r) for r in extras["serve"]}
    assert {"onnx", "onnxruntime"} <= {_requirement_name(r) for r in extras["export"]}
    # all: every feature (what sgdn 0.1.0 installed); .[dev] has it, so it runs the whole suite
    assert extras["all"] == ["sgdn[" + ",".join(e for e in EXTRAS if e not in ("all", "dev")) + "]"]
    assert [r for r in extras["dev"] if r.startswith("sgdn[")] == ["sgdn[all]"]


def test_constraints_pin_the_tested_torch_and_make_installs_with_them():
    pins = dict(
        line.split("==")
        for line in (ROOT / "constraints.txt").read_text().splitlines()
        if line and not line.startswith("#")
    )
    assert set(pins) >= {"torch", "torchvision"}
    makefile = (ROOT / "Makefile").read_text()
    assert "-c constraints.txt" in makefile
    assert re.search(r"INPUTS := .*constraints\.txt", makefile)  # the install stamp follows it


def test_require_names_the_extra_and_keeps_other_import_errors(tmp_path, monkeypatch):
    assert require("serve", "json").__name__ == "json"
    with pytest.raises(MissingExtra, match=r"needs the sim extra: pip install 'sgdn\[sim\]'"):
        require("sim", "sgdn_no_such_module")
    with pytest.raises(MissingExtra, match="sgdn_no_such_module is not installed"):
        check_installed("sim", "sgdn_no_such_module")
    with pytest.raises(ValueError, match="the extras are serve, sim"):
        require("simulation", "json")
    # an installed package whose own import is missing is not a missing extra
    (tmp_path / "sgdn_broken_package.py").write_text("import sgdn_missing_inside\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError) as raised:
        require("sim", "sgdn_broken_package")
    assert not isinstance(raised.value, MissingExtra)


def test_training_without_tensorboard_says_so_and_goes_on(tmp_path, monkeypatch):
    from sgdn.train.run_dir import RunDirectory

    monkeypatch.setitem(sys.modules, "tensorboard", None)
    note = RunDirectory(tmp_path / "run").open_tensorboard(1)
    assert note and "pip install 'sgdn[tensorboard]'" in note and "metrics.csv" in note


def test_core_detects_and_parses_with_no_extra_installed(tmp_path):
    from conftest import write_tiny_checkpoint

    checkpoint = write_tiny_checkpoint(tmp_path / "tiny.pt", num_angle_bins=6, seed=0)
    done = _run_core_only(
        "import numpy as np\n"
        "import sgdn, sgdn.detect\n"
        "from sgdn.cli import main\n"
        "from sgdn.detect.detector import GraspDetector\n"
        f"detector = GraspDetector.from_checkpoint({str(checkpoint)!r})\n"
        "print('detected:', detector.detect(np.zeros((64, 64, 3), np.uint8)) is not None)\n"
        "for command in ('predict', 'eval', 'train'):\n"
        "    try:\n"
        "        main([command, '--help'])\n"
        "    except SystemExit as done:\n"
        "        assert done.code == 0, (command, done.code)\n"
    )
    assert done.returncode == 0, done.stderr
    assert "detected: True" in done.stdout
    for command in ("predict", "eval", "train"):
        assert f"usage: sgdn {command}" in done.stdout


@pytest.mark.parametrize(
    ("argv", "extra"),
    [
        (["serve", "--checkpoint", "model.pt"], "serve"),
        (["label", "--images", ".", "--out", "labels", "--no-browser"], "serve"),
        (["sim", "--num", "1"], "sim"),
    ],
)
def test_a_command_without_its_extra_says_which_to_install(argv, extra):
    done = _run_core_only(f"from sgdn.cli import main\nsys.exit(main({argv!r}))\n")
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith(f"sgdn {argv[0]} needs the {extra} extra: ")
    assert f"pip install 'sgdn[{extra}]'" in lines[0]
