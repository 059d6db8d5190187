"""Hostile inputs of the detector API and of the data loaders: each bad value is a ValueError
(exit 2 on the command line) naming what was expected, never a traceback or a made-up result;
ground truth a loader cannot use is dropped or left out with a warning that counts it."""

from __future__ import annotations

import json
import shutil
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from conftest import write_tiny_checkpoint
from sgdn.cli import main
from sgdn.config import DataConfig, DetectConfig, ExperimentConfig, ModelConfig
from sgdn.data.cornell import CornellDataset
from sgdn.data.jacquard import JacquardDataset
from sgdn.data.sample import GroundTruth
from sgdn.detect.detector import GraspDetector
from sgdn.model import GraspOutputs
from sgdn.train.loaders import warn_if_unlabelled

K = 12
INTRINSICS = (300.0, 300.0, 64.0, 48.0)


class CentreModel(torch.nn.Module):
    """A grasp at every pixel, 0 degrees, 30 input px wide: a grasp is always found."""

    def forward(self, images):
        b, _, h, w = images.shape
        confidence = torch.stack([torch.zeros(b, h, w), torch.full((b, h, w), 5.0)], dim=1)
        angle = torch.zeros(b, K, h, w)
        angle[:, 0] = 5.0
        return GraspOutputs(confidence, angle, torch.full((b, 1, h, w), 30 / 150))


@pytest.fixture(scope="module")
def detector():
    cfg = ExperimentConfig(
        model=ModelConfig(num_angle_bins=K, input_size=64), data=DataConfig(), detect=DetectConfig()
    )
    return GraspDetector(CentreModel(), cfg)


RGB = np.full((96, 128, 3), 120, np.uint8)
DEPTH = np.full((96, 128), 0.6, np.float32)

BAD_DETECT = [
    ("0x0 image", {"rgb": np.zeros((0, 0, 3), np.uint8)}, "0 x 0 px, too small"),
    ("0xW image", {"rgb": np.zeros((0, 50, 3), np.uint8)}, "50 x 0 px, too small"),
    ("1x1 image", {"rgb": np.zeros((1, 1, 3), np.uint8)}, "at least 16 px"),
    ("depth HxWx3", {"depth": np.zeros((96, 128, 3), np.float32)}, r"\[H, W\] map .* depth\[\.\.\., 0\]"),
    ("depth of another size", {"depth": np.zeros((48, 64), np.float32)}, "depth is 64 x 48 but the image is 128 x 96"),
    ("intrinsics text", {"depth": DEPTH, "intrinsics": "abc"}, "intrinsics must be .* got the text 'abc'"),
    ("intrinsics fx NaN", {"depth": DEPTH, "intrinsics": (np.nan, 300, 64, 48)}, "intrinsics fx must be a finite"),
    ("intrinsics fy < 0", {"depth": DEPTH, "intrinsics": {"fx": 300, "fy": -3, "cx": 1, "cy": 1}}, "intrinsics fy .* must be > 0"),
    ("intrinsics cx text", {"depth": DEPTH, "intrinsics": {"fx": 300, "fy": 3, "cx": "a", "cy": 1}}, "intrinsics cx must be a number"),
    ("top_k NaN", {"top_k": float("nan")}, "top_k must be a whole number >= 1"),
    ("top_k 0", {"top_k": 0}, "top_k must be a whole number >= 1"),
    ("top_k 1.5", {"top_k": 1.5}, "top_k must be a whole number >= 1"),
    ("camera_to_world NaN", {"depth": DEPTH, "intrinsics": INTRINSICS, "camera_to_world": np.full((4, 4), np.nan)}, "camera_to_world must be finite"),
    ("camera_to_world 3x3", {"depth": DEPTH, "intrinsics": INTRINSICS, "camera_to_world": np.eye(3)}, "4x4 transform"),
]  # fmt: skip


@pytest.mark.parametrize(("case", "kwargs", "message"), BAD_DETECT, ids=[b[0] for b in BAD_DETECT])
def test_detect_refuses_bad_inputs_saying_what_was_expected(detector, case, kwargs, message):
    kwargs = dict(kwargs)
    with pytest.raises(ValueError, match=message):
        detector.detect(kwargs.pop("rgb", RGB), **kwargs)


def test_detect_of_a_folder_says_it_is_a_folder(detector, tmp_path):
    with pytest.raises(IsADirectoryError, match="is a folder, not an image file: pass"):
        detector.detect(tmp_path)


def test_good_inputs_still_give_grasps_and_poses(detector):
    result = detector.detect(RGB, depth=DEPTH, intrinsics=INTRINSICS, camera_to_world=np.eye(4))
    assert result.best is not None and result.poses[0] is not None
    assert detector.detect(np.full((16, 16, 3), 9, np.uint8)).best is not None  # the limit


@pytest.mark.parametrize("option", ["threshold", "bogus"])
def test_from_pretrained_with_an_unknown_keyword_lists_the_valid_ones(option):
    with pytest.raises(ValueError, match=rf"unknown detector option\(s\) \['{option}'\]; valid"):
        GraspDetector.from_pretrained("tabletop-small", **{option: 0.5})
    with pytest.raises(ValueError, match="confidence_threshold"):
        GraspDetector.from_pretrained("tabletop-small", **{option: 0.5})


# --- sgdn predict ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    folder = tmp_path_factory.mktemp("predict")
    write_tiny_checkpoint(folder / "tiny.pt", K, seed=0)
    cv2.imwrite(str(folder / "a.png"), np.full((96, 128, 3), 90, np.uint8))
    cv2.imwrite(str(folder / "one.png"), np.zeros((1, 1, 3), np.uint8))
    np.save(folder / "a.npy", DEPTH)
    return folder


def predict(capsys, folder: Path, *args) -> tuple[int, str]:
    code = main(
        ["predict", "--checkpoint", str(folder / "tiny.pt"), "--device", "cpu", *map(str, args)]
    )
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def test_predict_of_a_1x1_image_is_a_counted_failure(capsys, photo, tmp_path):
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a PNG")
    inputs = [photo / "one.png", broken, photo / "a.png"]
    code, text = predict(capsys, photo, *inputs, "--out", tmp_path / "o")
    assert code == 1, text
    assert "one.png: skipped" in text and "at least 16 px" in text and "Traceback" not in text
    assert "skipped 2 of 3 image(s): 1 smaller than 16 px a side, 1 could not be read" in text
    assert list(json.loads((tmp_path / "o" / "predictions.json").read_text())["images"]) != []


def test_predict_top_k_0_is_one_error_before_the_work(capsys, photo, tmp_path):
    code, text = predict(
        capsys, photo, str(photo / "a.png"), "--top-k", "0", "--out", tmp_path / "o"
    )
    assert code == 2 and text.count("\n") == 1 and "--top-k must be >= 1" in text, text
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("camera", "message"),
    [
        ('{"fx": NaN, "fy": 300, "cx": 64, "cy": 48}', "intrinsics fx must be a finite number"),
        ('{"fx": 300, "fy": -300, "cx": 64, "cy": 48}', "intrinsics fy (a focal length) must be > 0"),
        ('{"fx": 3, "fy": 3, "cx": 6, "cy": 4, "camera_to_world": [[NaN, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}', "camera_to_world must be finite"),
    ],
)  # fmt: skip
def test_predict_refuses_a_bad_camera_naming_the_key(capsys, photo, tmp_path, camera, message):
    (tmp_path / "cam.json").write_text(camera)
    code, text = predict(
        capsys, photo, str(photo / "a.png"), "--depth", str(photo / "a.npy"),
        "--intrinsics", str(tmp_path / "cam.json"), "--out", tmp_path / "o",
    )  # fmt: skip
    assert code == 2 and text.count("\n") == 1, text
    assert "cam.json: " + message in text


# --- data: nothing dropped or left out without a count ---------------------------------------


def cornell_corners(x: float, y: float, opening: float, jaw: float) -> str:
    """The 4 ``x y`` lines of an axis-aligned Cornell rectangle centred at (x, y)."""
    a, b = opening / 2, jaw / 2
    corners = [(x - a, y - b), (x + a, y - b), (x + a, y + b), (x - a, y + b)]
    return "".join(f"{cx} {cy}\n" for cx, cy in corners)


def test_cornell_counts_unusable_rectangles_and_unlabelled_photos(tmp_path):
    folder = tmp_path / "01"
    folder.mkdir()
    for name in ("pcd0100r.png", "pcd0101r.png", "pcd0102r.png"):
        cv2.imwrite(str(folder / name), np.zeros((64, 64, 3), np.uint8))
    good, flat = cornell_corners(32, 32, 20, 10), cornell_corners(32, 32, 0, 10)
    outside = cornell_corners(500, 300, 20, 10)
    (folder / "pcd0100cpos.txt").write_text(good + flat + outside)
    (folder / "pcd0101cpos.txt").write_text(good)
    with pytest.warns(UserWarning) as caught:
        dataset = CornellDataset(tmp_path)
    text = " | ".join(str(w.message) for w in caught)
    assert "1 rectangle(s) of zero area" in text and "1 rectangle(s) wholly outside" in text
    assert "left out 1 image(s) without their pcdXXXXcpos.txt" in text and "pcd0102r.png" in text
    assert dataset.num_dropped_rectangles == 2 and len(dataset) == 2
    assert len(dataset.ground_truth("pcd0100").rectangles) == 1


def jacquard_scene(root: Path, k: int, name: str = "abc", grasps: str | None = "32;32;0;20;10\n"):
    folder = root / name
    folder.mkdir(exist_ok=True)
    cv2.imwrite(str(folder / f"{k}_{name}_RGB.png"), np.zeros((64, 64, 3), np.uint8))
    if grasps is not None:
        (folder / f"{k}_{name}_grasps.txt").write_text(grasps)
    return folder


def test_jacquard_counts_unusable_rectangles_and_scenes_without_grasps(tmp_path):
    jacquard_scene(tmp_path, 0, grasps="32;32;0;20;10\n32;32;0;20;0\n900;900;0;20;10\n")
    jacquard_scene(tmp_path, 1, grasps=None)
    with pytest.warns(UserWarning) as caught:
        dataset = JacquardDataset(tmp_path, depth="none")
    text = " | ".join(str(w.message) for w in caught)
    assert "1 rectangle(s) of zero area, 1 rectangle(s) wholly outside the image" in text
    assert "left out 1 image(s) without their <id>_grasps.txt (" in text
    assert dataset.num_dropped_rectangles == 2 and dataset.image_ids == ["0_abc"]


def test_clean_samples_warn_of_nothing(cornell_samples, jacquard_samples):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert CornellDataset(cornell_samples).num_dropped_rectangles == 0
        assert JacquardDataset(jacquard_samples, depth="none").num_dropped_rectangles == 0


def test_relabel_skips_a_scene_whose_mask_is_1x1(capsys, tmp_path):
    root = tmp_path / "jq"
    root.mkdir()
    for k in range(2):
        folder = jacquard_scene(root, k)
        mask = np.zeros((64, 64), np.uint8)
        mask[24:40, 24:40] = 255
        cv2.imwrite(str(folder / f"{k}_abc_mask.png"), mask)
    cv2.imwrite(str(root / "abc" / "0_abc_mask.png"), np.full((1, 1), 255, np.uint8))
    code = main(
        ["relabel", "--data", f"jacquard:{root}", "--out", str(tmp_path / "o"), "--source", "masks"]
    )
    captured = capsys.readouterr()
    assert code == 1, captured.err
    assert "0_abc_mask.png: the mask is 1 x 1 but the image is 64 x 64" in captured.err
    assert "skipped 1 unreadable image(s)" in captured.out and "Traceback" not in captured.err
    shutil.rmtree(tmp_path / "o")


class EmptyLabels:
    """A dataset of three images whose ground truth has no rectangle."""

    image_ids = ["a", "b", "c"]

    def __len__(self) -> int:
        return 3

    def ground_truth(self, image_id: str) -> GroundTruth:
        return GroundTruth(np.zeros((0, 5)))


def test_training_on_labels_that_are_all_empty_warns():
    with pytest.warns(UserWarning, match="none of the 2 training image"):
        assert warn_if_unlabelled(EmptyLabels(), [0, 2]) is False
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_if_unlabelled(object(), None) is None  # nothing to check


# --- sgdn label: files found in its output folder and documents sent to it ------------------


def images_to_label(tmp_path: Path) -> Path:
    """A folder holding one grey 64 x 48 image, ``a.png``."""
    (tmp_path / "images").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "a.png"), np.full((48, 64, 3), 128, np.uint8))
    return tmp_path / "images"


@pytest.mark.parametrize("stored", ["[]", "3", '"text"', "null"])
def test_a_label_document_that_is_not_an_object_is_kept_not_a_500(tmp_path, stored):
    from fastapi.testclient import TestClient

    from sgdn.label.session import LabelSession, LabelSettings
    from sgdn.serve.app import create_app

    images, out = images_to_label(tmp_path), tmp_path / "out"
    for opened_first in (True, False):  # the page opens the image first; a client may not
        out.mkdir(exist_ok=True)
        (out / "aGrasps.json").write_text(stored)
        session = LabelSession(LabelSettings(images, out))
        app = create_app(None, labelling=session)
        with TestClient(app, raise_server_exceptions=False) as client:
            if opened_first:
                opened = client.get("/v1/label/images/0")
                assert opened.status_code == 200, opened.text
                (message,) = opened.json()["messages"]
                assert "aGrasps.json cannot be read" in message and "not an object" in message
            saved = client.put("/v1/label/images/0", json={"items": []})
        assert saved.status_code == 200, saved.text
        assert "kept the earlier aGrasps.json as" in saved.json()["messages"][0]
        (kept,) = out.glob("aGrasps.json.unreadable-*")
        assert kept.read_text() == stored
        shutil.rmtree(out)


@pytest.mark.parametrize("kind", [[], {}, None, 3])
def test_a_saved_item_whose_kind_is_not_text_is_a_422(tmp_path, kind):
    from fastapi.testclient import TestClient

    from sgdn.label.session import LabelSession, LabelSettings
    from sgdn.serve.app import create_app

    session = LabelSession(LabelSettings(images_to_label(tmp_path), tmp_path / "out"))
    with TestClient(create_app(None, labelling=session), raise_server_exceptions=False) as client:
        saved = client.put("/v1/label/images/0", json={"items": [{"kind": kind}]})
    assert saved.status_code == 422, saved.text
    assert "items[0].kind must be 'grasp', 'paint' or 'erase'" in saved.json()["error"]
