"""A Python client of the grasp service (``sgdn serve``), with the detector's API.

>>> client = GraspClient("http://127.0.0.1:8000")  # doctest: +SKIP
>>> detection = client.detect("scene.png", depth=depth_m, intrinsics=(fx, fy, cx, cy))  # doctest: +SKIP
>>> detection.best  # the same Detection GraspDetector.detect gives  # doctest: +SKIP

Images go as PNG (arrays) or as the file's own bytes (paths), depth as ``.npy`` float32
metres, intrinsics as JSON, so the service sees exactly the pixels the caller has.
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from sgdn.detect.detector import Detection
from sgdn.detect.inputs import ImageInput, load_rgb, parse_intrinsics
from sgdn.extras import require


class ServiceError(Exception):
    """The service refused a request (``status`` 4xx: the message says what it expected) or
    failed on it (5xx)."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(f"{status}: {message}")
        self.status = status
        self.message = message


class GraspClient:
    """``GraspClient(url).detect(rgb, depth=None, intrinsics=None) -> Detection``."""

    def __init__(self, url: str, timeout: float = 60.0) -> None:
        httpx = require("serve", "httpx")

        self.url = url.rstrip("/")
        self._http = httpx.Client(base_url=self.url, timeout=timeout)

    def detect(
        self,
        rgb: ImageInput,
        depth: np.ndarray | None = None,
        intrinsics: Any = None,
        top_k: int = 1,
        threshold: float | None = None,
    ) -> Detection:
        """Grasps in one image, in its pixels (see :meth:`GraspDetector.detect`)."""
        files = {"image": ("image.png", _image_bytes(rgb), "image/png")}
        if depth is not None:
            buffer = io.BytesIO()
            np.save(buffer, np.asarray(depth, np.float32))
            files["depth"] = ("depth.npy", buffer.getvalue(), "application/octet-stream")
        data: dict[str, str] = {"top_k": str(int(top_k))}
        if intrinsics is not None:
            fx, fy, cx, cy = parse_intrinsics(intrinsics)
            data["intrinsics"] = json.dumps({"fx": fx, "fy": fy, "cx": cx, "cy": cy})
        if threshold is not None:
            data["threshold"] = repr(float(threshold))
        return Detection.from_dict(
            self._answer(self._http.post("/v1/detect", files=files, data=data))
        )

    def model(self) -> dict:
        """The service's model: name, k, input size, gripper base, config digest, ..."""
        return self._answer(self._http.get("/v1/model"))

    def healthy(self) -> bool:
        httpx = require("serve", "httpx")

        try:
            return self._http.get("/healthz").status_code == 200
        except httpx.HTTPError:
            return False

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> GraspClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @staticmethod
    def _answer(response) -> dict:
        if response.status_code >= 400:
            try:
                message = response.json().get("error", response.text)
            except ValueError:
                message = response.text
            raise ServiceError(response.status_code, message)
        return response.json()


def _image_bytes(rgb: ImageInput) -> bytes:
    """A path's own bytes, or an array as PNG (lossless: the service sees the same pixels)."""
    if isinstance(rgb, str | Path):
        load_rgb(rgb)  # the same checks as the local detector, before sending
        return Path(rgb).read_bytes()
    import cv2

    image = load_rgb(rgb)
    ok, encoded = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise ValueError("could not encode the image as PNG")
    return encoded.tobytes()
