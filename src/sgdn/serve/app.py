"""The FastAPI application of the grasp service.

* ``POST /v1/detect``: multipart form or JSON (base64 files) with the fields of
  :mod:`sgdn.serve.requests`; answers ``{"grasps": [{"x", "y", "theta", "width", "base",
  "score"}], "poses": [...] (with depth and intrinsics), "no_grasp", "model", "timing_ms",
  "angles", "image_size", "affine", "pose_errors"}``: the grasp keys of PRED.json, in the
  image's pixels, best first (:meth:`sgdn.detect.detector.Detection.as_dict`); ``timing_ms``:
  ``read`` (the body, on the event loop), ``decode`` (the image, in a thread of its own as it
  arrives, so that the network never waits for it), ``queue``, ``batch`` (the batch's
  detection), ``batch_size`` and ``total``;
* ``GET /v1/model``: name, k, input size, gripper base, config digest, device, batching, the
  inference threads' torch threads (``threads``; None: torch's default), those of a batch of
  one (``lone_threads``) and, when they were measured at start-up, ``threads_measured_ms`` and
  ``lone_threads_measured_ms``, the batches run side by side (``lanes``; measured:
  ``lanes_measured_images_per_s``); from ``sgdn serve`` also uvicorn's ``http`` parser and
  event ``loop``;
* ``GET /healthz``: ``{"status": "ok"}``; the OpenAPI page is ``/docs``;
* ``GET /``: the web app (:mod:`sgdn.serve.webapp`): detections on your images; with a
  labelling session (``sgdn label``) also ``/label`` and the ``/v1/label/...`` routes.

Every bad request gets a 4xx ``{"error": message}`` saying what was expected; an unexpected
failure of one request is a 500 for that request only. Without a model (``sgdn label`` with no
checkpoint) ``/v1/detect`` and ``/v1/model`` answer 503. The detection service keeps no state
between requests, so it can be restarted at any moment; a labelling session keeps its state in
its output folder.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import os
import time
from contextlib import asynccontextmanager
from dataclasses import dataclass
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse
from starlette.concurrency import run_in_threadpool
from starlette.exceptions import HTTPException

from sgdn.detect.detector import GraspDetector
from sgdn.io import loads_json
from sgdn.serve.batcher import Answer, MicroBatcher
from sgdn.serve.requests import (
    FIELDS,
    RequestError,
    check_fields,
    decode_fields,
    from_base64,
)

FILE_FIELDS = ("image", "depth")


@dataclass(frozen=True)
class ServeSettings:
    """How the service batches and what it accepts (``sgdn serve``'s flags)."""

    max_batch: int = 8  # requests per network pass
    max_wait_ms: float = 5.0  # how long the first request of a batch waits for others
    max_body_mb: float = 20.0  # larger bodies get a 413
    threads: int | None = None  # torch CPU threads of the inference thread (None: measured)
    lone_threads: int | None = None  # those of a batch of one, when measured apart (None: threads)
    lanes: int | None = None  # batches run at once, one inference thread each (None: measured)
    model_name: str = ""  # what /v1/model calls the model (default: the config's name)

    def __post_init__(self) -> None:
        if self.max_batch < 1 or not self.max_wait_ms >= 0:
            raise ValueError("max batch must be >= 1 and max wait >= 0 ms")
        for name in ("threads", "lone_threads", "lanes"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise ValueError(f"{name} must be >= 1 (or left out: measured), got {value}")
        if not self.max_body_mb > 0:
            raise ValueError(f"max body must be > 0 MB, got {self.max_body_mb}")


def model_info(detector: GraspDetector, settings: ServeSettings) -> dict[str, Any]:
    """What ``GET /v1/model`` answers (also in every detection's ``model``)."""
    from sgdn.config import config_to_dict

    cfg = detector.config
    config = config_to_dict(cfg)
    digest = hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]
    return {
        "name": settings.model_name or cfg.name,
        "backbone": cfg.model.backbone,
        "num_angle_bins": detector.num_angle_bins,
        "input_size": detector.input_size,
        "gripper_base_px": detector.base_px,
        "confidence_threshold": detector.confidence_threshold,
        "config_digest": digest,
        "device": str(detector.device),
        "dtype": detector.dtype,
        "opening": detector.opening,
        "min_opening_px": detector.decoder.min_opening_px,
        "point_score": detector.decoder.point_score,
        "candidates": detector.candidates,
        "clearance_px": detector.clearance_px,
        "direction_floor": detector.direction_floor,
        "tta": detector.tta,
        "detect": detector.describe(),  # every detection setting (sgdn.config.DetectConfig)
        "backend": detector.backend,
        "max_batch": settings.max_batch,
        "max_wait_ms": settings.max_wait_ms,
        "threads": settings.threads,
        "lone_threads": settings.lone_threads or settings.threads,
        "lanes": settings.lanes or 1,
        "omp_wait_policy": os.environ.get("OMP_WAIT_POLICY", "default"),
    }


def create_app(
    detector: GraspDetector | None,
    settings: ServeSettings = ServeSettings(),
    labelling: Any = None,
    executor: Any = None,
    facts: dict[str, Any] | None = None,
) -> FastAPI:
    """The service around one loaded detector (or none), with the web app and, given a
    :class:`sgdn.label.session.LabelSession`, its labelling routes (module docstring).
    ``executor``: the inference thread the detector was loaded in
    (:func:`sgdn.serve.batcher.inference_executor`; default a new one); ``facts``: more of what
    ``/v1/model`` tells (how the threads were chosen)."""
    from sgdn.serve.webapp import add_webapp

    batcher = None
    info = None
    if detector is not None:
        batcher = MicroBatcher(
            detector.detect_requests, settings.max_batch, settings.max_wait_ms, settings.threads,
            executor, lone_threads=settings.lone_threads, lanes=settings.lanes or 1,
        )  # fmt: skip
        info = {**model_info(detector, settings), **(facts or {})}

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        if batcher is not None:
            await batcher.start()
        yield
        if batcher is not None:
            await batcher.stop()  # after the requests in flight are answered

    app = FastAPI(
        title="sgdn grasp service",
        description="Three-finger (and parallel-jaw) grasps from an image: POST /v1/detect.",
        lifespan=lifespan,
    )
    app.add_middleware(BodyLimit, max_bytes=int(settings.max_body_mb * 2**20))
    app.state.batcher = batcher

    @app.exception_handler(HTTPException)
    async def http_error(request: Request, error: HTTPException):
        return JSONResponse({"error": str(error.detail)}, status_code=error.status_code)

    @app.exception_handler(RequestError)
    async def request_error(request: Request, error: RequestError):
        return JSONResponse({"error": error.message}, status_code=error.status)

    @app.get("/healthz")
    async def healthz() -> dict:
        return {"status": "ok"}

    @app.get("/v1/model")
    async def model() -> dict:
        if batcher is None:
            raise RequestError(503, NO_MODEL)
        counts = {"batches": batcher.batches, "requests": batcher.requests}
        return {**info, **counts, "abandoned": batcher.abandoned}

    @app.post("/v1/detect")
    async def detect(request: Request) -> JSONResponse:
        if batcher is None:
            raise RequestError(503, NO_MODEL)
        started = time.perf_counter()
        with batcher.arrival():  # a batch being formed waits for this request
            fields = check_fields(await read_fields(request))  # a 4xx at once when malformed
            read = time.perf_counter()
            fields = await run_in_threadpool(decode_fields, fields)  # in a thread of its own
        decoded = time.perf_counter()
        try:
            answer = await until_disconnected(request, batcher.submit(fields))
        except ClientGone:  # nobody reads the answer (a queued request was dropped unrun)
            batcher.abandoned += 1
            return JSONResponse({"error": "the client closed the connection"}, status_code=499)
        except RequestError:
            raise  # a 4xx saying what was expected
        except Exception as error:  # one request's failure, reported to it alone
            message = f"internal error in this request: {type(error).__name__}: {error}"
            return JSONResponse({"error": message}, status_code=500)
        timing = {
            "read": 1000 * (read - started),
            "decode": 1000 * (decoded - read),
            "total": 1000 * (time.perf_counter() - started),
        }
        return JSONResponse(answer_json(answer, info, timing))

    add_webapp(app, info, labelling)
    return app


NO_MODEL = (
    "no model is loaded: start sgdn serve --checkpoint CKPT (or --model NAME), or sgdn label "
    "with --assist CKPT|NAME"
)


class BodyLimit:
    """ASGI middleware: a body larger than ``max_bytes`` gets a JSON 413, whether announced by
    ``Content-Length`` or streamed in chunks (then the request stops being read)."""

    def __init__(self, app, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = int(max_bytes)

    async def __call__(self, scope, receive, send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = dict(scope.get("headers") or {}).get(b"content-length")
        if declared is not None and declared.isdigit() and int(declared) > self.max_bytes:
            await self._too_large(send)
            return
        seen = 0
        started = False

        async def counted_receive():
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise _TooLarge
            return message

        async def tracked_send(message):
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, counted_receive, tracked_send)
        except _TooLarge:
            if not started:
                await self._too_large(send)

    async def _too_large(self, send) -> None:
        limit = self.max_bytes / 2**20
        body = json.dumps({"error": f"the request body is over the limit of {limit:g} MB"}).encode()
        headers = [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
        ]
        await send({"type": "http.response.start", "status": 413, "headers": headers})
        await send({"type": "http.response.body", "body": body})


class _TooLarge(Exception):
    pass


class ClientGone(Exception):
    """The client closed its connection before its answer was ready."""


async def until_disconnected(request: Request, work: Any) -> Any:
    """``await work`` unless the client disconnects first: then ``work`` is cancelled (a queued
    detection is dropped before the network runs) and :class:`ClientGone` is raised. The body
    must have been read: ASGI's ``receive`` then only ever says ``http.disconnect``."""

    async def gone() -> None:
        while (await request.receive())["type"] != "http.disconnect":
            pass

    task, watch = asyncio.ensure_future(work), asyncio.ensure_future(gone())
    try:
        await asyncio.wait({task, watch}, return_when=asyncio.FIRST_COMPLETED)
    finally:
        watch.cancel()
        if not task.done():
            task.cancel()
    if task.cancelled() or not task.done():
        raise ClientGone
    return task.result()


async def read_fields(request: Request) -> dict[str, Any]:
    """The request's fields: files as bytes, other values as text or JSON values."""
    kind = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if kind == "multipart/form-data":
        try:
            form = await request.form(max_files=len(FILE_FIELDS), max_fields=len(FIELDS))
        except HTTPException:
            raise
        except Exception as error:  # the multipart parser's errors: a malformed body
            raise RequestError(400, f"malformed multipart body ({error})") from None
        fields = {}
        for key, value in form.multi_items():
            if key in fields:
                raise RequestError(422, f"field {key!r} is given twice")
            fields[key] = await value.read() if hasattr(value, "read") else value
        return fields
    if kind == "application/json":
        try:
            body = loads_json(await request.body())
        except ValueError as error:
            raise RequestError(400, f"the body is not valid JSON ({error})") from None
        if not isinstance(body, dict):
            raise RequestError(422, f"the JSON body must be an object with {list(FIELDS)}")
        for key in FILE_FIELDS:
            if body.get(key) is not None:
                body[key] = from_base64(body[key], key)
        return body
    raise RequestError(
        415, f"send multipart/form-data or application/json, not {kind or 'no content type'!r}"
    )


def answer_json(answer: Answer, info: dict, timing: dict) -> dict[str, Any]:
    """The detection as the service's answer (module docstring)."""
    detection = answer.detection
    out = detection.as_dict()
    out["grasps"] = [{**g.as_dict(), "base": g.base} for g in detection.grasps]
    out["no_grasp"] = not detection.grasps
    if detection.maps is not None:
        out["maps"] = maps_json(detection.maps)
    out["model"] = info
    out["timing_ms"] = {
        **timing, "queue": answer.queue_ms, "batch": answer.batch_ms,
        "batch_size": answer.batch_size,
    }  # fmt: skip
    return out


def maps_json(maps: dict) -> dict[str, Any]:
    """The network's maps as the answer's ``maps``: ``{"height", "width", "confidence",
    "angle", "width_px"}``, each map base64 of little-endian float32 ``[height, width]`` in
    row-major order, at the network input (``affine`` maps the image's pixels to them):
    grasp probability, most probable angle (radians), width (network-input pixels)."""
    import base64

    import numpy as np

    def encode(array) -> str:
        return base64.b64encode(np.ascontiguousarray(array, "<f4").tobytes()).decode("ascii")

    height, width = maps["confidence"].shape
    return {
        "height": int(height), "width": int(width),
        "confidence": encode(maps["confidence"]), "angle": encode(maps["angle"]),
        "width_px": encode(maps["width"]),
    }  # fmt: skip
