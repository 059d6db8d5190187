"""The grasp service, for real: ``sgdn serve`` on a free port, good and bad requests over HTTP,
answers compared with the in-process GraspDetector on the same images."""

from __future__ import annotations

import base64
import io
import json
import os
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import cv2
import httpx
import numpy as np
import pytest

from conftest import write_tiny_checkpoint
from sgdn.client import GraspClient, ServiceError
from sgdn.detect.detector import GraspDetector
from sgdn.serve import process as serve_process

H, W = 72, 96
INTRINSICS = (300.0, 300.0, 48.0, 36.0)


def start_server(checkpoint, *flags):
    return serve_process.start_server(checkpoint, *flags)


def stop(process) -> None:
    serve_process.stop_server(process, timeout=30)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return write_tiny_checkpoint(tmp_path_factory.mktemp("serve") / "tiny.pt", 12, seed=3)


@pytest.fixture(scope="module")
def server(checkpoint):
    process, url = start_server(checkpoint, "--max-body-mb", "1", "--max-batch", "8")
    yield url
    stop(process)


@pytest.fixture(scope="module")
def local(checkpoint):
    return GraspDetector.from_checkpoint(checkpoint, device="cpu")


def image(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return cv2.GaussianBlur(rng.integers(0, 255, (H, W, 3), dtype=np.uint8), (0, 0), 2)


def png(rgb: np.ndarray) -> bytes:
    return cv2.imencode(".png", np.ascontiguousarray(rgb[:, :, ::-1]))[1].tobytes()


def npy(array: np.ndarray) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def same_grasps(answer: dict, detection) -> None:
    got = [
        (g["x"], g["y"], g["theta"], g["width"], g["base"], g["score"]) for g in answer["grasps"]
    ]
    want = [(g.x, g.y, g.theta, g.width, g.base, g.score) for g in detection.grasps]
    assert len(got) == len(want)
    np.testing.assert_allclose(
        np.array(got).reshape(-1, 6), np.array(want).reshape(-1, 6), atol=1e-4
    )


def test_health_model_and_openapi(server):
    assert httpx.get(f"{server}/healthz").json() == {"status": "ok"}
    model = httpx.get(f"{server}/v1/model").json()
    assert {"name", "num_angle_bins", "input_size", "gripper_base_px", "config_digest"} <= set(
        model
    )
    assert model["num_angle_bins"] == 12 and model["input_size"] == 64
    assert model["min_opening_px"] == 0.0  # the checkpoint's detect.min_opening_px
    assert model["point_score"] == "grasp"  # the checkpoint's detect.point_score
    from sgdn.config import DETECT_FIELDS

    assert set(model["detect"]) == set(DETECT_FIELDS)  # every detection setting
    assert (model["detect"]["sigma"], model["detect"]["crop"]) == (0.0, "center")
    # sgdn serve's idle OpenMP threads sleep unless the environment chose otherwise
    assert model["omp_wait_policy"] == os.environ.get("OMP_WAIT_POLICY", "PASSIVE")
    # no --threads: measured at start-up on a CPU of several cores, the fewest within 5 %
    lanes = model.get("lanes_measured_images_per_s", {})
    for key in ("threads", "lone_threads"):  # batches at --max-batch, lone requests after a gap
        measured = {int(c): ms for c, ms in model.get(f"{key}_measured_ms", {}).items()}
        if key == "threads" and model["lanes"] > 1:
            assert model[key] == 1  # batches side by side, one torch thread each
        elif measured:
            assert model[key] == fewest_within_5_percent(measured)
        else:
            assert model[key] is None
    # and whether batches run side by side, one lane a core: when >= 5 % faster
    if lanes:
        cores = max(int(key.split("x")[0]) for key in lanes)
        batch_ms = {int(c): ms for c, ms in model["threads_measured_ms"].items()}
        parallel = lanes[f"{cores}x1"] >= 1.05 * lanes[f"1x{fewest_within_5_percent(batch_ms)}"]
        assert model["lanes"] == (cores if parallel else 1)
    else:
        assert model["lanes"] == 1
    # uvicorn's compiled HTTP parser and event loop, which make test installs; images decoded
    # as they arrive
    assert (model["http"], model["loop"]) == ("httptools", "uvloop")
    assert "/v1/detect" in httpx.get(f"{server}/openapi.json").json()["paths"]


def fewest_within_5_percent(ms_by_threads: dict[int, float]) -> int:
    """The fewest threads whose milliseconds are within 5 % of the fastest."""
    fastest = min(ms_by_threads.values())
    return min(c for c, ms in ms_by_threads.items() if ms <= 1.05 * fastest)


def test_multipart_and_json_answers_equal_the_local_detector(server, local):
    rgb = image(1)
    files = {"image": ("a.png", png(rgb), "image/png")}
    multipart = httpx.post(
        f"{server}/v1/detect", files=files, data={"top_k": "3", "threshold": "0"}
    )
    assert multipart.status_code == 200, multipart.text
    answer = multipart.json()
    same_grasps(answer, _local(local, rgb, 3, 0.0))
    assert answer["no_grasp"] is False and set(answer["grasps"][0]) >= {
        "x",
        "y",
        "theta",
        "width",
        "base",
        "score",
    }
    assert {"read", "decode", "queue", "batch", "total"} <= set(answer["timing_ms"])
    body = {"image": base64.b64encode(png(rgb)).decode(), "top_k": 3, "threshold": 0.0}
    as_json = httpx.post(f"{server}/v1/detect", json=body).json()
    same_grasps(as_json, _local(local, rgb, 3, 0.0))


def _local(detector, rgb, top_k, threshold):
    from dataclasses import replace

    original = detector.decoder
    detector.decoder = replace(original, confidence_threshold=threshold)
    try:
        return detector.detect(rgb, top_k=top_k)
    finally:
        detector.decoder = original


def test_poses_with_depth_and_intrinsics_and_the_client(server, local):
    rgb, depth = image(2), np.full((H, W), 0.6, np.float32)
    with GraspClient(server) as client:
        remote = client.detect(rgb, depth=depth, intrinsics=INTRINSICS, top_k=2, threshold=0.0)
        assert client.model()["input_size"] == 64 and client.healthy()
    mine = _local_poses(local, rgb, depth)
    as_rows = [[g.x, g.y, g.theta, g.width, g.base, g.score] for g in remote.grasps]
    np.testing.assert_allclose(
        as_rows, [[g.x, g.y, g.theta, g.width, g.base, g.score] for g in mine.grasps], atol=1e-4
    )
    assert remote.poses is not None and len(remote.poses) == len(mine.poses)
    for a, b in zip(remote.poses, mine.poses, strict=True):
        np.testing.assert_allclose(a.position, b.position, atol=1e-6)
        np.testing.assert_allclose(a.rotation, b.rotation, atol=1e-6)
    # 16-bit PNG depth in millimetres works too
    mm = (depth * 1000).astype(np.uint16)
    files = {
        "image": ("a.png", png(rgb), "image/png"),
        "depth": ("d.png", cv2.imencode(".png", mm)[1].tobytes(), "image/png"),
    }
    data = {"intrinsics": json.dumps([[300, 0, 48], [0, 300, 36], [0, 0, 1]]), "threshold": "0"}
    answer = httpx.post(f"{server}/v1/detect", files=files, data=data).json()
    assert answer["poses"][0]["position"][2] == pytest.approx(0.6, abs=1e-3)


def _local_poses(detector, rgb, depth):
    from dataclasses import replace

    original = detector.decoder
    detector.decoder = replace(original, confidence_threshold=0.0)
    try:
        return detector.detect(rgb, depth=depth, intrinsics=INTRINSICS, top_k=2)
    finally:
        detector.decoder = original


BAD = [
    ("not an image", {"files": {"image": ("a.png", b"hello", "image/png")}}, 400),
    ("truncated", {"files": {"image": ("a.png", png(image())[:200], "image/png")}}, 400),
    ("16-bit image", {"files": {"image": ("a.png", cv2.imencode(".png", np.zeros((8, 8), np.uint16))[1].tobytes(), "image/png")}}, 422),
    ("depth of another size", {"files": {"image": ("a.png", png(image()), "image/png"), "depth": ("d.npy", npy(np.ones((5, 5), np.float32)), "x")}, "data": {"intrinsics": json.dumps(dict(zip("fx fy cx cy".split(), INTRINSICS, strict=True)))}}, 422),
    ("NaN intrinsics", {"files": {"image": ("a.png", png(image()), "image/png"), "depth": ("d.npy", npy(np.ones((H, W), np.float32)), "x")}, "data": {"intrinsics": '{"fx": NaN, "fy": 1, "cx": 1, "cy": 1}'}}, 422),
    ("unknown field", {"files": {"image": ("a.png", png(image()), "image/png")}, "data": {"colour": "red"}}, 422),
    ("top_k out of range", {"files": {"image": ("a.png", png(image()), "image/png")}, "data": {"top_k": "0"}}, 422),
    ("threshold out of range", {"files": {"image": ("a.png", png(image()), "image/png")}, "data": {"threshold": "2"}}, 422),
    ("missing image", {"data": {"top_k": "1"}, "files": {"depth": ("d.npy", npy(np.ones((2, 2), np.float32)), "x")}}, 422),
    ("body over the limit", {"files": {"image": ("a.png", b"\0" * (2 * 2**20), "image/png")}}, 413),
    ("not base64", {"json": {"image": "!!!"}}, 400),
    ("JSON not an object", {"json": [1, 2]}, 422),
    ("wrong content type", {"content": b"abc", "headers": {"content-type": "text/plain"}}, 415),
    ("1x1 image", {"files": {"image": ("a.png", png(np.zeros((1, 1, 3), np.uint8)), "image/png")}}, 422),
    ("0 x W depth", {"files": {"image": ("a.png", png(image()), "image/png"), "depth": ("d.npy", npy(np.ones((0, W), np.float32)), "x")}, "data": {"intrinsics": json.dumps(dict(zip("fx fy cx cy".split(), INTRINSICS, strict=True)))}}, 422),
    ("depth not a depth", {"files": {"image": ("a.png", png(image()), "image/png"), "depth": ("d.png", png(image()), "image/png")}, "data": {"intrinsics": "[[1,0,1],[0,1,1],[0,0,1]]"}}, 422),
]  # fmt: skip


@pytest.mark.parametrize(("case", "request_kwargs", "status"), BAD, ids=[b[0] for b in BAD])
def test_bad_requests_get_a_4xx_saying_what_was_expected(server, case, request_kwargs, status):
    response = httpx.post(f"{server}/v1/detect", **request_kwargs)
    assert response.status_code == status, response.text
    assert response.json()["error"]
    assert httpx.get(f"{server}/healthz").status_code == 200  # still serving


def test_concurrent_requests_are_batched_and_all_answered(server, local):
    images = [image(10 + i) for i in range(16)]
    before = httpx.get(f"{server}/v1/model").json()

    def send(rgb):
        return httpx.post(f"{server}/v1/detect", files={"image": ("a.png", png(rgb), "image/png")}, data={"threshold": "0"}, timeout=60)  # fmt: skip

    with ThreadPoolExecutor(16) as pool:
        answers = list(pool.map(send, images))
    assert all(a.status_code == 200 for a in answers)
    for rgb, answer in zip(images, answers, strict=True):
        same_grasps(answer.json(), _local(local, rgb, 1, 0.0))
    after = httpx.get(f"{server}/v1/model").json()
    assert after["requests"] - before["requests"] == 16
    assert after["batches"] - before["batches"] < 16  # some requests shared a network pass


def test_graceful_shutdown_finishes_requests_in_flight(checkpoint):
    # also: the pure-Python parser and loop still serve (where httptools / uvloop are missing),
    # and candidates checked against depth answer as the local detector with the same settings
    flags = ("--max-wait-ms", "1500", "--max-batch", "4", "--http", "h11", "--loop", "asyncio",
             "--candidates", "5", "--clearance-px", "1", "--direction-floor", "0.2")  # fmt: skip
    process, url = start_server(checkpoint, *flags)
    model = httpx.get(f"{url}/v1/model").json()
    assert (model["http"], model["loop"]) == ("h11", "asyncio")
    assert (model["candidates"], model["clearance_px"], model["direction_floor"]) == (5, 1.0, 0.2)
    rgb, depth = image(6), np.full((H, W), 0.6, np.float32)
    depth[10:30, 20:40] = 0.55  # something above the table for fingertips to meet
    files = {"image": ("a.png", png(rgb), "image/png"), "depth": ("d.npy", npy(depth), "x")}
    answer = httpx.post(f"{url}/v1/detect", files=files, data={"top_k": "2", "threshold": "0"})
    local = GraspDetector.from_checkpoint(
        checkpoint, candidates=5, clearance_px=1.0, direction_floor=0.2, confidence_threshold=0.0
    )
    same_grasps(answer.json(), local.detect(rgb, depth=depth, top_k=2))
    files = {"image": ("a.png", png(image(5)), "image/png")}
    built = httpx.Request("POST", f"{url}/v1/detect", files=files)
    body, kind = built.read(), built.headers["content-type"]

    half_sent = threading.Event()

    def slowly():  # the body in two halves, a second apart: in flight when SIGTERM comes
        yield body[: len(body) // 2]
        half_sent.set()  # httpx asks for the next chunk: the first is on its way
        time.sleep(1.0)
        yield body[len(body) // 2 :]

    with ThreadPoolExecutor(1) as pool:
        post = pool.submit(
            httpx.post, f"{url}/v1/detect", content=slowly(), headers={"content-type": kind},
            timeout=60,
        )  # fmt: skip
        assert half_sent.wait(30)
        time.sleep(0.2)
        process.send_signal(signal.SIGTERM)
        answer = post.result()
        assert answer.status_code == 200, answer.text
        assert answer.json()["timing_ms"]["read"] > 400  # it was still being read
    # uvicorn re-raises the signal once it has shut down gracefully
    assert process.wait(timeout=30) in (0, -signal.SIGTERM)


def test_client_errors_carry_the_status(server):
    with GraspClient(server) as client, pytest.raises(ServiceError) as error:
        client.detect(image(), top_k=500)
    assert error.value.status == 422 and "top_k" in error.value.message


def test_the_service_counts_clients_that_left_and_keeps_answering(server):
    import socket
    from urllib.parse import urlsplit

    before = httpx.get(f"{server}/v1/model").json()["abandoned"]
    request = httpx.Request("POST", f"{server}/v1/detect", files={"image": ("a.png", png(image(7)), "image/png")})  # fmt: skip
    body = request.read()
    head = "".join(f"{k}: {v}\r\n" for k, v in request.headers.items())
    address = urlsplit(server)
    for _ in range(3):  # send the whole request, then hang up without reading the answer
        with socket.create_connection((address.hostname, address.port)) as connection:
            connection.sendall(f"POST /v1/detect HTTP/1.1\r\n{head}\r\n".encode() + body)
    deadline = time.time() + 30
    while httpx.get(f"{server}/v1/model").json()["abandoned"] < before + 3:
        assert time.time() < deadline, "the service did not notice the clients leave"
        time.sleep(0.1)
    answer = httpx.post(f"{server}/v1/detect", files={"image": ("a.png", png(image(8)), "image/png")})  # fmt: skip
    assert answer.status_code == 200


def test_malloc_arenas_are_capped_unless_the_environment_says(monkeypatch):
    from sgdn.serve.server import limit_malloc_arenas

    monkeypatch.setenv("MALLOC_ARENA_MAX", "4")
    assert limit_malloc_arenas() is False  # the user's setting wins
    monkeypatch.delenv("MALLOC_ARENA_MAX")
    assert limit_malloc_arenas() is True  # glibc here


def test_depth_alone_is_taken_for_the_crop_and_intrinsics_alone_are_refused():
    import json

    from sgdn.serve.requests import RequestError, parse_fields

    depth = np.full((H, W), 0.6, np.float32)
    request = parse_fields({"image": png(image()), "depth": npy(depth)})
    assert request.intrinsics is None and request.depth.shape == (H, W)
    intrinsics = json.dumps(dict(zip("fx fy cx cy".split(), INTRINSICS, strict=True)))
    with pytest.raises(RequestError, match="got no 'depth'") as refused:
        parse_fields({"image": png(image()), "intrinsics": intrinsics})
    assert refused.value.status == 422


def test_server_settings_refuse_unknown_parsers_and_loops():
    from sgdn.serve.server import ServerSettings, protocols

    with pytest.raises(ValueError, match="http must be one of"):
        ServerSettings("model.pt", http="gunicorn")
    with pytest.raises(ValueError, match="loop one of"):
        ServerSettings("model.pt", loop="trio")
    assert protocols(ServerSettings("model.pt", http="h11", loop="asyncio")) == {
        "http": "h11", "loop": "asyncio"
    }  # fmt: skip
