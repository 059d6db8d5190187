"""A spec's ``@scale=S``: an image given at S of the reference pixel scale becomes the same
network input as the full-size one, in training, validation, the cache and the detector."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sgdn.config import AugmentConfig
from sgdn.data import open_dataset
from sgdn.data.cache import ResizedCache
from sgdn.data.crops import image_scale
from sgdn.data.spec import split_pixel_scale
from sgdn.data.transforms import build_eval_transform, build_train_transform
from sgdn.detect.preprocess import InputCrop, network_inputs

SIZE = 160  # the network input of these tests


def smooth_scene(height: int = 480, width: int = 640) -> np.ndarray:
    """A 640 x 480 RGB photo of two soft blobs on a grey table (smooth, so a half-size copy
    enlarged twice is the same picture within resampling)."""
    rows, cols = np.mgrid[0:height, 0:width].astype(np.float32)
    blob = np.exp(-(((cols - 300) / 60) ** 2 + ((rows - 250) / 40) ** 2))
    blob2 = np.exp(-(((cols - 380) / 30) ** 2 + ((rows - 200) / 50) ** 2))
    image = 100 + 120 * blob[..., None] * np.array([1.0, 0.3, 0.2])
    image = image + 90 * blob2[..., None] * np.array([0.1, 0.8, 0.4])
    return np.clip(image, 0, 255).astype(np.uint8)


HALF_WINDOW = (60, 20, 200)  # x0, y0, side of the half-size photo's square crop


def write_cornell(folder: Path, image: np.ndarray, factor: float) -> Path:
    """One Cornell image ``pcd0100`` with one rectangle: ``image`` itself (``factor`` 1), or
    the :data:`HALF_WINDOW` crop of it at half its pixels (``factor`` 0.5: square, like the
    published crops, so a longer-side rule would enlarge it 3.2 times, not 2)."""
    import cv2

    folder.mkdir(parents=True)
    corners = np.array([(300, 230), (300, 270), (320, 270), (320, 230)], float)
    if factor != 1:
        size = (round(image.shape[1] * factor), round(image.shape[0] * factor))
        x0, y0, side = HALF_WINDOW
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)[
            y0 : y0 + side, x0 : x0 + side
        ]
        corners = (
            (corners + 0.5) * factor - 0.5 - (x0, y0)
        )  # pixel centres, as the resize maps them
    cv2.imwrite(str(folder / "pcd0100r.png"), image[..., ::-1])
    (folder / "pcd0100cpos.txt").write_text("".join(f"{x} {y}\n" for x, y in corners))
    return folder


@pytest.fixture(scope="module")
def full_and_half(tmp_path_factory):
    root = tmp_path_factory.mktemp("pixel_scale")
    image = smooth_scene()
    full = open_dataset(f"cornell:{write_cornell(root / 'full', image, 1.0)}")
    half = open_dataset(f"cornell:{write_cornell(root / 'half', image, 0.5)}@scale=0.5")
    return full[0], half[0]


def assert_same_input(a, b, tolerance: float = 1.0) -> None:
    difference = np.abs(a.image.astype(np.float32) - b.image.astype(np.float32))
    assert difference.mean() < tolerance, difference.mean()
    np.testing.assert_allclose(a.rectangles[:, :2], b.rectangles[:, :2], atol=0.6)
    np.testing.assert_allclose(a.rectangles[:, 3:], b.rectangles[:, 3:], atol=0.6)


def test_spec_suffix_sets_the_pixel_scale(full_and_half):
    full, half = full_and_half
    assert full.pixel_scale is None and half.pixel_scale == 0.5
    assert half.image.shape == (200, 200, 3)
    assert split_pixel_scale("cornell:/d@scale=0.7") == ("cornell:/d", 0.7)
    assert split_pixel_scale("cornell:/d") == ("cornell:/d", None)
    with pytest.raises(ValueError, match="@scale must be a number > 0"):
        open_dataset("cornell:/nowhere@scale=zero")


def test_joined_parts_keep_their_own_scale(tmp_path):
    image = smooth_scene()
    a = write_cornell(tmp_path / "a", image, 1.0)
    b = write_cornell(tmp_path / "b" / "x", image, 0.5)
    (b / "pcd0100r.png").rename(b / "pcd0101r.png")
    (b / "pcd0100cpos.txt").rename(b / "pcd0101cpos.txt")
    joined = open_dataset(f"cornell:{a}+cornell:{b.parent}@scale=0.5")
    assert [joined[i].pixel_scale for i in range(2)] == [None, 0.5]


def test_pixel_scale_replaces_the_long_side():
    assert image_scale((200, 200), 0.5, 640, pixel_scale=0.5) == 1.0
    assert image_scale((200, 200), 0.5, 640) == 1.6  # the long side alone: objects too large
    assert image_scale((224, 224), 1.0, 640, pixel_scale=0.7) == pytest.approx(1 / 0.7)
    assert image_scale((224, 224), 1.0, 640) == pytest.approx(640 / 224)  # 2.9x too large


def test_eval_transform_gives_the_full_size_input(full_and_half):
    full, half = full_and_half
    transform = build_eval_transform(SIZE, "center", 0.5, long_side=640)
    assert_same_input(transform(full), transform(half))


def test_train_transform_gives_the_full_size_input(full_and_half):
    full, half = full_and_half
    augment = AugmentConfig(
        crop_size=SIZE, rotate=False, zoom_range=(1.0, 1.0), scale=0.5, long_side=640
    )
    transform = build_train_transform(augment)
    a = transform(full, np.random.default_rng(0))
    b = transform(half, np.random.default_rng(0))
    assert_same_input(a, b)


def test_cache_stores_the_sample_at_the_reference_size(full_and_half, tmp_path):
    full, half = full_and_half
    image = smooth_scene()
    spec = f"cornell:{write_cornell(tmp_path / 'half', image, 0.5)}@scale=0.5"
    cached = ResizedCache(open_dataset(spec), tmp_path / "cache", 0.5, 640)[0]
    assert cached.pixel_scale is None and cached.image.shape == (200, 200, 3)
    transform = build_eval_transform(SIZE, "center", 1.0, long_side=None)
    reference = build_eval_transform(SIZE, "center", 0.5, long_side=640)(full)
    assert_same_input(reference, transform(cached))


def test_detector_input_uses_the_pixel_scale(full_and_half):
    import torch

    full, half = full_and_half
    crop = InputCrop(SIZE, "center", 0.5, long_side=640)
    batch, affines = network_inputs(
        [full.image, half.image], crop, torch.device("cpu"), pixel_scales=[None, 0.5]
    )
    assert (batch[0] - batch[1]).abs().mean().item() * 255 < 1.0
    # the same original point lands on the same input pixel
    point_full, point_half = np.array([300.0, 250.0, 1.0]), np.array([89.75, 104.75, 1.0])
    np.testing.assert_allclose(affines[0] @ point_full, affines[1] @ point_half, atol=1e-6)
