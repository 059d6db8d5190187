"""A service request's fields, checked: each bad field is a 4xx with what was expected.

Fields (multipart form parts, or the keys of a JSON body with base64 strings for files):

* ``image`` (required): PNG or JPEG bytes, 8-bit grey, RGB or RGBA (used as RGB, as OpenCV
  decodes it);
* ``depth``: a 16-bit single-channel PNG in millimetres, or a ``.npy`` float array in metres,
  the size of the image (zero and non-finite values are missing depth);
* ``intrinsics``: JSON ``{"fx", "fy", "cx", "cy"}`` or a 3x3 matrix, in the image's pixels;
* ``top_k``: grasps to return (1 to :data:`MAX_TOP_K`, default 1);
* ``threshold``: grasp probability a grasp must exceed, in ``[0, 1)`` (default: the model's);
* ``maps``: ``true`` to get the network's confidence, angle and width maps too (the web app's
  heat overlay; default false).

Status codes: 400 malformed (not an image, truncated, not base64 or JSON), 413 body too large
(checked by the app) or image over :data:`~sgdn.detect.inputs.MAX_IMAGE_PIXELS`, 415 neither multipart nor JSON, 422 well-formed but unusable (unknown
fields, depth of another size, non-finite intrinsics, out-of-range numbers).
"""

from __future__ import annotations

import base64
import binascii
import io
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sgdn.detect.detector import DetectRequest
from sgdn.detect.inputs import (
    ImageTooLarge,
    check_image_pixels,
    check_image_side,
    image_header_size,
)
from sgdn.io import loads_json

FIELDS = ("image", "depth", "intrinsics", "top_k", "threshold", "maps")
MAX_TOP_K = 100


class RequestError(Exception):
    """A request the service cannot answer: ``status`` (4xx) and a message for the client."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status
        self.message = message


@dataclass(frozen=True)
class CheckedFields:
    """A request's fields checked, its files not yet decoded (:func:`check_fields`)."""

    image: bytes
    depth: bytes | None
    intrinsics: tuple[float, float, float, float] | None
    top_k: int
    threshold: float | None
    maps: bool


def parse_fields(fields: dict[str, Any]) -> DetectRequest:
    """A :class:`DetectRequest` from raw fields (bytes for files, strings or JSON values else)."""
    return decode_fields(check_fields(fields))


def check_fields(fields: dict[str, Any]) -> CheckedFields:
    """Every check that needs no decoding (names, numbers, intrinsics, the image's format and
    size from its header): cheap, so that the service answers these at once."""
    unknown = sorted(set(fields) - set(FIELDS))
    if unknown:
        raise RequestError(422, f"unknown field(s) {unknown}; expected some of {list(FIELDS)}")
    if fields.get("image") is None:
        raise RequestError(422, "missing field 'image' (PNG or JPEG bytes)")
    check_image(fields["image"])
    intrinsics = (
        None if fields.get("intrinsics") is None else parse_intrinsics(fields["intrinsics"])
    )
    if intrinsics is not None and fields.get("depth") is None:  # depth alone helps the crop
        raise RequestError(422, "7D poses need both 'depth' and 'intrinsics' (got no 'depth')")
    top_k = _integer(fields.get("top_k", 1), "top_k", 1, MAX_TOP_K)
    threshold = None
    if fields.get("threshold") is not None:
        threshold = _number(fields["threshold"], "threshold")
        if not 0.0 <= threshold < 1.0:
            raise RequestError(422, f"'threshold' must be in [0, 1), got {threshold}")
    maps = _boolean(fields.get("maps", False), "maps")
    return CheckedFields(fields["image"], fields.get("depth"), intrinsics, top_k, threshold, maps)


def decode_fields(fields: CheckedFields) -> DetectRequest:
    """The request with its image (and depth) decoded: 400 / 422 when they do not decode into
    what is expected."""
    rgb = decode_image(fields.image)
    depth = None if fields.depth is None else decode_depth(fields.depth, rgb.shape)
    return DetectRequest(
        rgb, depth, fields.intrinsics, fields.top_k, fields.threshold, return_maps=fields.maps
    )


def from_base64(value: Any, name: str) -> bytes:
    """The bytes of a JSON body's base64 field."""
    if not isinstance(value, str):
        raise RequestError(422, f"'{name}' must be a base64 string in a JSON body")
    try:
        return base64.b64decode(value, validate=True)
    except (binascii.Error, ValueError):
        raise RequestError(400, f"'{name}' is not valid base64") from None


def check_image(data: Any) -> None:
    """400 unless ``data`` starts as a PNG or JPEG does and has a readable header, 413 when the
    header gives more pixels than the limit (a huge image may compress to a small body)."""
    if not (data[:8] == b"\x89PNG\r\n\x1a\n" or data[:3] == b"\xff\xd8\xff"):
        raise RequestError(400, "'image' is neither PNG nor JPEG")
    try:
        check_image_pixels(*image_header_size(data), "'image'")
    except ImageTooLarge as error:
        raise RequestError(413, str(error)) from None
    except ValueError as error:
        raise RequestError(400, f"'image' is not a complete PNG or JPEG ({error})") from None


def decode_image(data: bytes) -> np.ndarray:
    """``uint8 [H, W, 3]`` RGB from PNG/JPEG bytes (one decode); 400 when they are not a
    complete image, 422 when the image is not 8-bit."""
    import cv2

    check_image(data)
    # as the local detector reads files (IMREAD_COLOR: EXIF orientation applied, grey and
    # RGBA as RGB), keeping the bit depth so that 16-bit images are refused, not rescaled
    flags = cv2.IMREAD_COLOR | cv2.IMREAD_ANYDEPTH
    decoded = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    if decoded is None:
        raise RequestError(400, "'image' is not a complete PNG or JPEG (truncated or corrupt)")
    if decoded.dtype != np.uint8:
        raise RequestError(
            422, f"'image' must be 8-bit, got {decoded.dtype} (send depth as 'depth')"
        )
    try:
        check_image_side(*decoded.shape[:2], "'image'")
    except ValueError as error:
        raise RequestError(422, str(error)) from None
    return cv2.cvtColor(decoded, cv2.COLOR_BGR2RGB)  # 0.04 ms; a numpy flip copy took 1.6


def decode_depth(data: bytes, image_shape) -> np.ndarray:
    """Depth in metres from a 16-bit PNG (mm) or ``.npy`` (metres), checked against the image."""
    if data[:6] == b"\x93NUMPY":
        try:
            depth = np.load(io.BytesIO(data), allow_pickle=False)
        except (OSError, ValueError, EOFError) as error:
            raise RequestError(400, f"'depth' is not a readable .npy array ({error})") from None
        if not np.issubdtype(depth.dtype, np.floating):
            raise RequestError(422, f"'depth' .npy must be float metres, got {depth.dtype}")
    else:
        depth = _png_depth(data)
    if depth.ndim != 2:
        raise RequestError(422, f"'depth' must be a single-channel [H, W] map, got {depth.shape}")
    if depth.shape != tuple(image_shape[:2]):
        raise RequestError(
            422, f"'depth' is {depth.shape[0]}x{depth.shape[1]} but the image is "
            f"{image_shape[0]}x{image_shape[1]}: send the depth registered to the image",
        )  # fmt: skip
    return np.asarray(depth, np.float32)


def _png_depth(data: bytes) -> np.ndarray:
    import cv2

    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise RequestError(400, "'depth' must be a 16-bit PNG (millimetres) or a .npy (metres)")
    depth = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if depth is None:
        raise RequestError(400, "'depth' is not a readable PNG")
    if depth.dtype != np.uint16:
        raise RequestError(422, f"'depth' PNG must be 16-bit millimetres, got {depth.dtype}")
    return depth.astype(np.float32) / 1000.0


def parse_intrinsics(value: Any) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` from JSON text or a JSON value: a dict or a 3x3 matrix."""
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, str):
        try:
            value = loads_json(value)
        except ValueError:
            raise RequestError(400, "'intrinsics' is not JSON") from None
    from sgdn.detect.inputs import parse_intrinsics as parse
    from sgdn.pose import check_intrinsics

    try:
        return check_intrinsics(parse(value))
    except (TypeError, ValueError) as error:
        raise RequestError(422, f"'intrinsics': {error}") from None


def _number(value: Any, name: str) -> float:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, bool):
        raise RequestError(422, f"'{name}' must be a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise RequestError(422, f"'{name}' must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise RequestError(422, f"'{name}' must be a finite number, got {value!r}")
    return number


def _boolean(value: Any, name: str) -> bool:
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, bool):
        return value
    if isinstance(value, str) and value.strip().lower() in ("true", "1", "false", "0"):
        return value.strip().lower() in ("true", "1")
    raise RequestError(422, f"'{name}' must be true or false, got {value!r}")


def _integer(value: Any, name: str, low: int, high: int) -> int:
    number = _number(value, name)
    if number != int(number) or not low <= number <= high:
        raise RequestError(422, f"'{name}' must be an integer in [{low}, {high}], got {value!r}")
    return int(number)
