"""The JSON and YAML parsers fed anything (hypothesis): the config loader and the predictions
reader give a result or a ``ValueError`` naming the file; the services' JSON routes answer
2xx or 4xx, never 500 (``SGDN_HYPOTHESIS_EXAMPLES=2000`` for a longer search)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import write_tiny_checkpoint

SETTINGS = settings(
    max_examples=int(os.environ.get("SGDN_HYPOTHESIS_EXAMPLES", 60)),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
YAML_PIECES = st.sampled_from([
    "model:", "train:", "  lr: ", "1e38", "&a", "*a", "[", "]", "{", "}", "- ", ": ", "\n", "  ",
    "!!python/object:os.system", "!!binary", "? ", "[1]: 2", "2001-13-45", "~", "'", '"', "%YAML",
    "---", "...", "<<: *a", "num_angle_bins: ", "yes", "0x1f", ".nan", "|", ">", "#", "\t",
])  # fmt: skip
YAML_TEXT = st.one_of(
    st.lists(YAML_PIECES, max_size=30).map("".join),
    st.text(max_size=200),
    st.integers(1, 3000).map(lambda n: "[" * n + "]" * n),
    st.integers(1, 3000).map(lambda n: "a:\n" + "".join(f"{' ' * k}b{k}:\n" for k in range(n))),
)
JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.floats(), st.integers(), st.text(max_size=5)),
    lambda children: st.one_of(
        st.lists(children, max_size=3), st.dictionaries(st.text(max_size=6), children, max_size=4)
    ),
    max_leaves=12,
)
JSON_TEXT = st.one_of(
    JSON_VALUES.map(json.dumps),
    st.text(max_size=200),
    st.integers(1, 200_000).map(lambda n: '{"images": ' + "[" * n + "]" * n + "}"),
    st.integers(1, 200_000).map(lambda n: '{"a": ' * n + "1" + "}" * n),
)
BYTES = st.one_of(st.binary(max_size=300), JSON_TEXT.map(lambda t: t.encode("utf-8", "replace")))


def _file(name: str, content: bytes) -> Path:
    path = Path(tempfile.mkdtemp()) / name
    path.write_bytes(content)
    return path


def _result_or_named_error(call, path: Path) -> None:
    try:
        call()
    except (ValueError, FileNotFoundError) as error:
        assert str(path) in str(error), error


@SETTINGS
@given(st.one_of(YAML_TEXT.map(lambda t: t.encode("utf-8", "surrogatepass")), st.binary()))
def test_the_config_loader_takes_any_bytes(content):
    from sgdn.config import load_config

    path = _file("config.yaml", content)
    _result_or_named_error(lambda: load_config(path), path)


@SETTINGS
@given(BYTES)
def test_the_predictions_reader_takes_any_bytes(content):
    from sgdn.predictions import read_predictions

    path = _file("pred.json", content)
    _result_or_named_error(lambda: read_predictions(path), path)


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    """A TestClient of the detection service with a labelling session of one image."""
    import cv2
    import numpy as np
    from fastapi.testclient import TestClient

    from sgdn.detect.detector import GraspDetector
    from sgdn.label.session import LabelSession, LabelSettings
    from sgdn.serve.app import create_app

    folder = tmp_path_factory.mktemp("fuzz")
    (folder / "images").mkdir()
    cv2.imwrite(str(folder / "images" / "a.png"), np.full((48, 64, 3), 128, np.uint8))
    detector = GraspDetector.from_checkpoint(write_tiny_checkpoint(folder / "t.pt", 12, seed=1))
    session = LabelSession(LabelSettings(folder / "images", folder / "out"))
    with TestClient(create_app(detector, labelling=session), raise_server_exceptions=False) as c:
        yield c


ROUTES = (("POST", "/v1/detect"), ("PUT", "/v1/label/images/0"))
FIELDS = st.fixed_dictionaries(
    {},
    optional={
        "image": st.one_of(JSON_VALUES, st.sampled_from(["iVBORw0KGgo=", "", "===="])),
        "depth": JSON_VALUES, "intrinsics": st.one_of(JSON_VALUES, JSON_TEXT),
        "top_k": JSON_VALUES, "threshold": JSON_VALUES, "maps": JSON_VALUES,
        "items": st.one_of(JSON_VALUES, st.lists(st.dictionaries(
            st.sampled_from(["kind", "x", "y", "theta", "width", "points"]), JSON_VALUES))),
    },
)  # fmt: skip


def _never_500(client, method: str, route: str, body: bytes) -> None:
    answer = client.request(
        method, route, content=body, headers={"content-type": "application/json"}
    )
    assert answer.status_code < 500, (route, body[:200], answer.text[:300])
    if answer.status_code >= 400:
        assert "error" in answer.json()


@SETTINGS
@given(route=st.sampled_from(ROUTES), body=BYTES)
def test_the_services_json_routes_answer_any_bytes_with_4xx(client, route, body):
    _never_500(client, *route, body)


@SETTINGS
@given(route=st.sampled_from(ROUTES), fields=FIELDS)
def test_the_services_json_routes_answer_any_fields_with_4xx(client, route, fields):
    _never_500(client, *route, json.dumps(fields).encode())


@pytest.mark.parametrize(("route", "depth"), [(ROUTES[0], 100_000), (ROUTES[1], 50_000)])
def test_a_json_body_nested_deep_is_a_400(client, route, depth):
    answer = client.request(
        route[0], route[1], content=b"[" * depth + b"]" * depth,
        headers={"content-type": "application/json"},
    )  # fmt: skip
    assert answer.status_code == 400 and "deeper than" in answer.json()["error"]


def test_intrinsics_nested_deep_is_a_4xx(client):
    deep = "[" * 100_000 + "]" * 100_000
    answer = client.post("/v1/detect", json={"image": "iVBORw0KGgo=", "intrinsics": deep})
    assert 400 <= answer.status_code < 500
