"""Every parser of user files, fed arbitrary text: a result or a ``ValueError`` naming the file,
never another exception (hypothesis; ``SGDN_HYPOTHESIS_EXAMPLES=2000`` for a longer search)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

SETTINGS = settings(
    max_examples=int(os.environ.get("SGDN_HYPOTHESIS_EXAMPLES", 60)),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
NUMBER = st.one_of(
    st.integers(-1000, 1000).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.sampled_from(["nan", "NaN", "-inf", "1e-4", "1,5", "", "x", "0x10", "１"]),
)
LINES = st.lists(
    st.lists(NUMBER, min_size=0, max_size=6).map(" ".join), min_size=0, max_size=12
).map("\n".join)
TEXT = st.one_of(
    LINES, st.text(max_size=200), st.binary(max_size=100).map(lambda b: b.decode("latin-1"))
)


def _file(name: str, content: str | bytes) -> Path:
    folder = Path(tempfile.mkdtemp())
    path = folder / name
    if isinstance(content, str):
        content = content.encode("utf-8", "surrogatepass")
    path.write_bytes(content)
    return path


def _named_error(call, path: Path) -> None:
    try:
        call()
    except ValueError as error:
        assert str(path) in str(error), error


@SETTINGS
@given(TEXT)
def test_label_files(text):
    from sgdn.data.labels import read_label_file

    path = _file("xLabel.txt", text)
    _named_error(lambda: read_label_file(path, (20, 30)), path)


@SETTINGS
@given(TEXT)
def test_cornell_rectangle_files(text):
    from sgdn.data.cornell import read_cornell_rectangles

    path = _file("pcd0100cpos.txt", text)
    _named_error(lambda: read_cornell_rectangles(path), path)


@SETTINGS
@given(
    st.lists(st.lists(NUMBER, min_size=0, max_size=6).map(";".join), max_size=8).map("\r\n".join)
)
def test_jacquard_grasp_files(text):
    from sgdn.data.jacquard import read_jacquard_grasps

    path = _file("0_abc_grasps.txt", text)
    _named_error(lambda: read_jacquard_grasps(path), path)


JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.floats(), st.integers(), st.text(max_size=5)),
    lambda children: st.one_of(
        st.lists(children, max_size=3), st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=12,
)
GRASP = st.fixed_dictionaries(
    {k: st.one_of(st.floats(), st.integers(), st.text(max_size=3), st.booleans()) for k in ("x", "y", "theta", "width")},
    optional={"score": JSON_VALUES, "base": JSON_VALUES},
)  # fmt: skip
PRED = st.one_of(
    JSON_VALUES,
    st.fixed_dictionaries(
        {"images": st.lists(st.fixed_dictionaries({"id": st.one_of(st.text(max_size=4), st.integers(0, 3)), "grasps": st.lists(st.one_of(GRASP, JSON_VALUES), max_size=3)}), max_size=4)}
    ),
)  # fmt: skip


@SETTINGS
@given(PRED)
def test_prediction_files(data):
    from sgdn.predictions import read_predictions

    path = _file("pred.json", json.dumps(data))
    try:
        predictions, dropped = read_predictions(path)
    except ValueError as error:
        assert str(path) in str(error)
        return
    for grasps in predictions.values():
        for g in grasps:
            assert all(np.isfinite([g.x, g.y, g.theta, g.width]))


@SETTINGS
@given(st.lists(st.tuples(st.sampled_from(["train.lr", "train.epochs", "model.num_angle_bins", "data.split", "loss.positive_weight", "train.max_minutes", "nosuch.key", "train"]), st.text(max_size=8)), max_size=3))  # fmt: skip
def test_config_overrides(pairs):
    from sgdn.config import load_config

    try:
        load_config(None, [f"{k}={v}" for k, v in pairs])
    except ValueError:
        pass


@SETTINGS
@given(st.one_of(JSON_VALUES, st.fixed_dictionaries({k: st.one_of(st.floats(), st.text(max_size=3), st.integers()) for k in ("fx", "fy", "cx", "cy")})))  # fmt: skip
def test_camera_files(data):
    from sgdn.detect.inputs import read_camera_file

    path = _file("camera.yaml", json.dumps(data))
    try:
        read_camera_file(path)
    except ValueError as error:
        assert str(path) in str(error)
