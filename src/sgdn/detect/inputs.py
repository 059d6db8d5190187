"""Inputs of detection: images, depth maps and camera files, read with a clear error each.

* images: ``uint8 [H, W, 3]`` RGB arrays, or files OpenCV reads (converted from BGR);
* depth: ``float32 [H, W]`` metres from ``.npy`` / float ``.tif(f)``, or 16-bit ``.png`` in
  millimetres;
* camera: ``(fx, fy, cx, cy)`` in pixels, from 4 numbers, a 3x3 matrix, a dict, or a JSON/YAML
  file (:func:`read_camera_file`, optionally with ``camera_to_world`` and ``depth_is_range``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

ImageInput = np.ndarray | str | Path
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
MAX_IMAGE_PIXELS = 50_000_000
"""The largest image the service and the web app decode (50 MP: 150 MB as RGB); a larger one,
however well it compresses, is refused before decoding with :func:`check_image_pixels`."""
MIN_IMAGE_SIDE = 16
"""The shortest image side detected in (pixels; :func:`check_image_side`): the backbone's output
stride, below which the whole image is under one cell of its coarsest map and every grasp would
be made up from the padding around it."""


class ImageTooLarge(ValueError):
    """An image over :data:`MAX_IMAGE_PIXELS` (the message says its size and the limit)."""


class ImageTooSmall(ValueError):
    """An image with a side under :data:`MIN_IMAGE_SIDE` pixels (the message says its size and
    the limit)."""


def check_image_pixels(width: int, height: int, what: str = "the image") -> None:
    """:class:`ImageTooLarge` saying the size and the limit when ``width x height`` exceeds
    :data:`MAX_IMAGE_PIXELS`."""
    if int(width) * int(height) > MAX_IMAGE_PIXELS:
        raise ImageTooLarge(
            f"{what} is {width} x {height} = {width * height / 1e6:.0f} MP, over the limit of "
            f"{MAX_IMAGE_PIXELS / 1e6:.0f} MP: downscale it"
        )


def image_header_size(source: bytes | str | Path) -> tuple[int, int]:
    """``(width, height)`` from an image file's header (bytes or a path), without decoding the
    pixels; ``ValueError`` when it is no image format Pillow knows, :class:`ImageTooLarge` when
    Pillow finds it too large to open."""
    import io

    from PIL import Image

    try:
        opened = Image.open(io.BytesIO(source) if isinstance(source, bytes) else source)
    except Image.DecompressionBombError:  # Pillow refuses to open far larger images itself
        raise ImageTooLarge(
            f"the image is larger than {2 * Image.MAX_IMAGE_PIXELS / 1e6:.0f} MP, over the limit "
            f"of {MAX_IMAGE_PIXELS / 1e6:.0f} MP: downscale it"
        ) from None
    except Exception as error:  # PIL raises many types for files that are no image
        raise ValueError(f"not an image ({error})") from None
    with opened as img:
        return img.size


DEPTH_SUFFIXES = (".npy", ".tiff", ".tif", ".png")


def load_rgb(image: ImageInput) -> np.ndarray:
    """An ``uint8 [H, W, 3]`` RGB array from an array or an image file path.

    Raises ``TypeError``/``ValueError``/``FileNotFoundError`` saying what was expected.
    """
    if isinstance(image, str | Path):
        import cv2

        path = Path(image)
        if path.is_dir():
            raise IsADirectoryError(
                f"{path} is a folder, not an image file: pass an image file (PNG, JPEG, BMP), "
                "a list of them, or collect_images([folder]) for every image in it"
            )
        if not path.is_file():
            raise FileNotFoundError(f"image file {path} does not exist")
        _check_decodable(path, "image (expected PNG, JPEG, BMP)")
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise ValueError(f"{path}: not an image OpenCV can read (expected PNG, JPEG, ...)")
        check_image_side(*bgr.shape[:2], str(path))
        return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    if not isinstance(image, np.ndarray):
        raise TypeError(
            "expected an RGB image as a numpy uint8 array [H, W, 3] or an image file path, "
            f"got {type(image).__name__}"
        )
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an RGB image [H, W, 3], got an array of shape {image.shape}")
    if image.dtype != np.uint8:
        raise ValueError(
            f"expected a uint8 RGB image (values 0-255), got dtype {image.dtype}; "
            "convert with (image * 255).round().astype(np.uint8) if it is in [0, 1]"
        )
    check_image_side(*image.shape[:2])
    return image


def check_image_side(height: int, width: int, what: str = "the image") -> None:
    """:class:`ImageTooSmall` (a ValueError) when a side of an image is under
    :data:`MIN_IMAGE_SIDE` pixels, saying its size and the limit (0 x W images included)."""
    if min(height, width) < MIN_IMAGE_SIDE:
        raise ImageTooSmall(
            f"{what} is {width} x {height} px, too small to detect grasps in: each side must be "
            f"at least {MIN_IMAGE_SIDE} px (the network's coarsest cell)"
        )


def parse_intrinsics(intrinsics: Any) -> tuple[float, float, float, float]:
    """``(fx, fy, cx, cy)`` in pixels from 4 numbers, a 3x3 camera matrix or a dict with those
    keys; each finite and ``fx, fy > 0`` (:func:`sgdn.pose.check_intrinsics`), else a
    ValueError naming the value and what was expected."""
    from sgdn.pose import check_intrinsics

    if isinstance(intrinsics, dict):
        missing = [k for k in ("fx", "fy", "cx", "cy") if k not in intrinsics]
        if missing:
            raise ValueError(f"intrinsics dict lacks {missing}; expected fx, fy, cx, cy")
        for key in ("fx", "fy", "cx", "cy"):
            _number(intrinsics[key], f"intrinsics {key}")
        return check_intrinsics([intrinsics[k] for k in ("fx", "fy", "cx", "cy")])
    expected = "(fx, fy, cx, cy), a 3x3 camera matrix or a dict with fx, fy, cx, cy"
    if isinstance(intrinsics, str | bytes):
        raise ValueError(f"intrinsics must be {expected}, got the text {intrinsics!r}")
    try:
        values = np.asarray(intrinsics, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"intrinsics must be {expected} of numbers, got {intrinsics!r}") from None
    if values.shape == (3, 3):
        return check_intrinsics((values[0, 0], values[1, 1], values[0, 2], values[1, 2]))
    if values.shape == (4,):
        return check_intrinsics(values)
    raise ValueError(f"intrinsics must be {expected}, got shape {values.shape}")


def _number(value: Any, name: str) -> float:
    """``value`` as a float, or a ValueError naming ``name`` (booleans refused)."""
    try:
        if isinstance(value, bool):
            raise TypeError
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number (pixels), got {value!r}") from None


def collect_images(inputs: list[str]) -> list[Path]:
    """Image files from files and folders (folders: ``*.png *.jpg *.jpeg *.bmp``, sorted)."""
    images: list[Path] = []
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not found:
                raise ValueError(f"{path}: no images ({', '.join(IMAGE_SUFFIXES)}) in this folder")
            images.extend(found)
        elif path.is_file():
            images.append(path)
        else:
            raise FileNotFoundError(f"{path}: no such image file or folder")
    stems = [p.stem for p in images]
    duplicates = sorted({s for s in stems if stems.count(s) > 1})
    if duplicates:
        raise ValueError(f"several inputs share the output name(s) {duplicates}; rename them")
    from sgdn.data.spec import image_id_of_file

    ids = [image_id_of_file(p) for p in images]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    if duplicates:
        raise ValueError(f"several inputs share the image id(s) {duplicates}; rename them")
    return images


def read_depth(path: str | Path) -> np.ndarray:
    """A depth map in metres from ``.npy``, float ``.tif(f)`` (metres) or 16-bit ``.png`` (mm)."""
    import cv2

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"depth file {path} does not exist")
    if path.suffix.lower() == ".npy":
        try:
            depth = np.load(path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as error:
            raise ValueError(f"{path}: not a .npy array of depths ({error})") from None
    else:
        _check_decodable(path, "depth image")
        depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if depth is None:
            raise ValueError(f"{path}: not a depth image OpenCV can read")
        if depth.dtype == np.uint16:
            depth = depth.astype(np.float32) / 1000.0
    if not isinstance(depth, np.ndarray) or not np.issubdtype(depth.dtype, np.number):
        raise ValueError(f"{path}: expected a numeric [H, W] depth map")
    depth = np.asarray(depth, np.float32)
    if depth.ndim != 2:
        raise ValueError(f"{path}: expected a single-channel [H, W] depth map, got {depth.shape}")
    return depth


def _check_decodable(path: Path, what: str) -> None:
    """Raise a clean error for a corrupt or truncated image file before OpenCV decodes it
    (OpenCV's decoders print their own complaint to the terminal and return nothing)."""
    from PIL import Image

    try:
        with Image.open(path) as img:
            img.verify()
    except Exception as error:  # PIL raises many types for corrupt files; name the file
        raise ValueError(f"{path}: not a readable {what} ({error})") from None


def depth_files_for(depth: list[str] | None, images: list[Path]) -> list[Path | None]:
    """The depth file of each image: one file per image in order, or one folder searched for
    ``<image stem>`` + each of :data:`DEPTH_SUFFIXES`; ``None`` everywhere without depth."""
    if depth is None:
        return [None] * len(images)
    if len(depth) == 1 and Path(depth[0]).is_dir():
        folder = Path(depth[0])
        out: list[Path | None] = []
        for image in images:
            found = [folder / f"{image.stem}{s}" for s in DEPTH_SUFFIXES]
            found = [p for p in found if p.is_file() and p != image]
            if not found:
                raise FileNotFoundError(
                    f"no depth for {image.name} in {folder} (looked for {image.stem}"
                    f"{{{','.join(DEPTH_SUFFIXES)}}})"
                )
            out.append(found[0])
        return out
    if len(depth) != len(images):
        raise ValueError(f"--depth got {len(depth)} files for {len(images)} images")
    return [Path(d) for d in depth]


def read_camera_file(path: str | Path) -> dict:
    """``{"intrinsics": (fx, fy, cx, cy), "camera_to_world": 4x4 | None, "depth_is_range"}``."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"camera file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as error:
        mark = getattr(error, "problem_mark", None)  # where the parser stopped, when it knows
        where = f"{path}:{mark.line + 1}" if mark is not None else str(path)
        problem = getattr(error, "problem", None) or type(error).__name__
        raise ValueError(f"{where}: not a JSON/YAML camera file ({problem})") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path}: not a JSON/YAML camera file (not UTF-8 text)") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping with fx, fy, cx, cy (or K)")
    try:
        intrinsics = parse_intrinsics(data["K"] if "K" in data else data)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None
    transform = data.get("camera_to_world")
    if transform is not None:
        from sgdn.pose import check_camera_to_world

        try:
            transform = check_camera_to_world(transform)
        except ValueError as error:
            raise ValueError(f"{path}: {error}") from None
    return {
        "intrinsics": intrinsics,
        "camera_to_world": transform,
        "depth_is_range": bool(data.get("depth_is_range", False)),
    }
