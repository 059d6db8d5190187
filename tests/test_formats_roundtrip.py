"""Dataset formats as a user meets them: ``sgdn synth`` layouts read back by their loaders,
real Jacquard scenes through ``sgdn relabel`` and ``sgdn eval-predictions``, and bad input.

Cornell and Jacquard store parallel-jaw (symmetric) rectangles, so directional synthetic
rectangles come back once per ``theta`` / ``theta + pi`` pair and are compared modulo pi; the
sgdn layout keeps directions and is compared on the circle (mod 2 pi).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from conftest import shared_data
from sgdn.cli import main
from sgdn.data import open_dataset
from sgdn.data.labels import label_from_rectangles
from sgdn.data.splits import make_split
from sgdn.data.synth import SynthConfig, SynthDataset
from sgdn.data.writers import symmetric_unique
from sgdn.geometry import TriangleGrasp
from sgdn.predictions import write_predictions

NUM, SEED, SIZE = 3, 1, 64


def _angle_error(a, b, period):
    return np.abs(np.remainder(np.asarray(a) - b + period / 2, period) - period / 2)


def _same_rectangles(expected, got, period, xy_tol):
    """Each row of either set has a partner in the other (angles modulo ``period``)."""
    assert len(expected) == len(got)
    for left, right in ((expected, got), (got, expected)):
        for r in left:
            close = np.abs(right[:, [0, 1, 3, 4]] - r[[0, 1, 3, 4]]).max(axis=1) < xy_tol
            assert (close & (_angle_error(right[:, 2], r[2], period) < 1e-3)).any(), r


@pytest.fixture(scope="module")
def scenes():
    data = SynthDataset(NUM, SEED, SynthConfig(image_size=SIZE))
    return [data[i] for i in range(NUM)]


def _synth(tmp_path, fmt):
    out = tmp_path / fmt
    argv = ["synth", "--out", str(out), "--num", str(NUM), "--seed", str(SEED)]
    assert main([*argv, "--size", str(SIZE), "--format", fmt]) == 0
    return out


def test_sgdn_layout_round_trip(tmp_path, scenes):
    out = _synth(tmp_path, "sgdn")
    data = open_dataset(f"sgdn:{out}")
    assert data.image_ids == [s.image_id for s in scenes]
    objects = (out / "objects.txt").read_text().splitlines()
    assert objects == [f"{s.image_id} {s.image_id}" for s in scenes]
    for scene in scenes:
        back = data[data.image_ids.index(scene.image_id)]
        for suffix in ("r.png", "Label.txt", "Rectangles.txt", "d.tiff", "mask.png"):
            assert (out / f"{scene.image_id}{suffix}").is_file()
        np.testing.assert_array_equal(back.image, scene.image)
        np.testing.assert_array_equal(back.depth, scene.depth)
        np.testing.assert_array_equal(back.mask, scene.mask)  # object ids, not just 0/1
        assert back.object_id == scene.image_id and back.directional
        _same_rectangles(scene.rectangles, back.rectangles, 2 * math.pi, 1e-4)
        for name in ("confidence", "any_angle"):
            np.testing.assert_array_equal(getattr(back.label, name), getattr(scene.label, name))
        np.testing.assert_allclose(back.label.width, scene.label.width, atol=1e-4)
        np.testing.assert_allclose(
            np.sort(back.label.angles, axis=0), np.sort(scene.label.angles, axis=0), atol=1e-5
        )


def test_cornell_layout_round_trip(tmp_path, scenes):
    out = _synth(tmp_path, "cornell")
    data = open_dataset(f"cornell:{out}")
    assert data.image_ids == ["pcd0100", "pcd0101", "pcd0102"]
    assert sorted(p.name for p in out.iterdir()) == ["01", "synth.json", "z.txt"]
    z_lines = (out / "z.txt").read_text().splitlines()
    assert all(re.fullmatch(r"\d{4} \S+ \S+", line) for line in z_lines)
    assert [line.split()[:2] for line in z_lines] == [
        [f"{100 + k:04d}", s.image_id] for k, s in enumerate(scenes)
    ]
    for k, scene in enumerate(scenes):
        image_id = f"pcd{100 + k:04d}"
        back = data[k]
        assert back.image_id == image_id and back.object_id == scene.image_id
        expected = symmetric_unique(scene.rectangles)
        lines = (out / "01" / f"{image_id}cpos.txt").read_text().splitlines()
        assert len(lines) == 4 * len(expected)
        assert all(re.fullmatch(r"-?\d+\.\d{3} -?\d+\.\d{3}", line) for line in lines)
        assert (out / "01" / f"{image_id}cneg.txt").read_text() == ""
        np.testing.assert_array_equal(back.image, scene.image)
        np.testing.assert_array_equal(back.depth, scene.depth)
        assert back.mask is None and not back.directional  # Cornell carries neither
        # 3 decimals on the corners: centres / sides within ~1e-3 px, angles mod pi
        _same_rectangles(expected, back.rectangles, math.pi, 5e-3)


def test_cornell_reads_hand_written_rectangle(tmp_path):
    import cv2

    (tmp_path / "01").mkdir()
    cv2.imwrite(str(tmp_path / "01" / "pcd0100r.png"), np.zeros((48, 64, 3), np.uint8))
    # opening along +x from (10, 20) to (40, 20), jaw 10 px down: angle 0, centre (25, 25)
    (tmp_path / "01" / "pcd0100cpos.txt").write_text("10 20 \n40 20\n40 30\n10 30\n")
    rect = open_dataset(f"cornell:{tmp_path}").ground_truth("pcd0100").rectangles
    np.testing.assert_allclose(rect, [[25, 25, 0, 30, 10]], atol=1e-12)


def test_jacquard_layout_round_trip(tmp_path, scenes):
    out = _synth(tmp_path, "jacquard")
    data = open_dataset(f"jacquard:{out}")
    assert len(data) == NUM
    for scene in scenes:
        digest = hashlib.md5(scene.image_id.encode()).hexdigest()
        image_id = f"0_{digest}"
        folder = out / digest
        names = sorted(p.name for p in folder.iterdir())
        suffixes = ("RGB.png", "grasps.txt", "mask.png", "perfect_depth.tiff")
        assert names == sorted([f"{image_id}_{s}" for s in (*suffixes, "stereo_depth.tiff")])
        back = data[data.image_ids.index(image_id)]
        assert back.object_id == digest and not back.directional
        np.testing.assert_array_equal(back.image, scene.image)
        np.testing.assert_array_equal(back.depth, scene.depth)
        np.testing.assert_array_equal(back.mask, scene.mask > 0)  # Jacquard masks are 0/255
        raw = (folder / f"{image_id}_grasps.txt").read_bytes()
        lines = raw.split(b"\r\n")
        assert lines[-1] == b"" and all(b"\n" not in ln for ln in lines)
        expected = symmetric_unique(scene.rectangles)
        records = [[float(v) for v in ln.decode().split(";")] for ln in lines[:-1]]
        assert len(records) == len(expected) and all(len(r) == 5 for r in records)
        thetas = np.array([r[2] for r in records])
        assert np.all((thetas > -90) & (thetas <= 90))  # the real files' range
        # mirrored degrees: the loader's angle is -theta, modulo pi
        assert np.all(_angle_error(back.rectangles[:, 2], -np.radians(thetas), math.pi) < 1e-6)
        _same_rectangles(expected, back.rectangles, math.pi, 1e-4)


def test_jacquard_repeated_jaw_lines_and_mirrored_angle(tmp_path):
    folder = tmp_path / "abc"
    folder.mkdir()
    (folder / "0_abc_grasps.txt").write_bytes(b"10;20;30;40;5\r\n10;20;30;40;12.5\r\n")
    rects = open_dataset(f"jacquard:{tmp_path}").ground_truth("0_abc").rectangles
    # one grasp, two jaw sizes: two rectangles, angle -30 degrees (counter-clockwise)
    np.testing.assert_allclose(
        rects, [[10, 20, -math.pi / 6, 40, 5], [10, 20, -math.pi / 6, 40, 12.5]], atol=1e-12
    )


def test_writing_into_a_non_empty_folder_is_refused(tmp_path, capsys):
    out = _synth(tmp_path, "jacquard")
    argv = ["synth", "--out", str(out), "--num", "1", "--size", str(SIZE), "--format", "jacquard"]
    assert main(argv) == 2  # used to add 1_<hash> scenes beside the first write's 0_<hash>
    assert "not empty" in capsys.readouterr().err
    assert len(open_dataset(f"jacquard:{out}")) == NUM


# --------------------------------------------------------------------------------------------
# Real Jacquard scenes


@pytest.fixture(scope="module")
def jacquard():
    return open_dataset(f"jacquard:{shared_data('jacquard-samples')}")


def test_real_jacquard_ids_objects_and_split(jacquard, jacquard_samples):
    files = sorted(jacquard_samples.glob("*/*_grasps.txt"))
    assert len(jacquard) == len(files) > 0
    for path in files:
        image_id = path.name[: -len("_grasps.txt")]
        k, digest = image_id.split("_", 1)
        assert k.isdigit() and digest == path.parent.name
        assert jacquard.object_id(image_id) == digest
        assert len(jacquard.ground_truth(image_id).rectangles) == len(
            path.read_bytes().strip().split(b"\r\n")
        )
    split = make_split(jacquard, "object-wise", seed=0)
    train = {jacquard.object_id(i) for i in split.train}
    test = {jacquard.object_id(i) for i in split.test}
    assert train and test and not train & test
    assert sorted(split.train + split.test) == sorted(jacquard.image_ids)


def test_real_jacquard_relabel_reads_back_as_sgdn(jacquard, jacquard_samples, tmp_path):
    out = tmp_path / "relabelled"
    assert (
        main(
            ["relabel", "--data", f"jacquard:{jacquard_samples}", "--out", str(out), "--limit", "2"]
        )
        == 0
    )
    back = open_dataset(f"sgdn:{out}")
    assert back.image_ids == jacquard.image_ids[:2]
    for k, image_id in enumerate(back.image_ids):
        sample = back[k]
        assert sample.object_id == jacquard.object_id(image_id)
        assert sample.image.shape == (1024, 1024, 3) and sample.label.num_pixels > 0
        # the mask keeps feasible directions of Jacquard's own rectangles (theta or theta + pi;
        # the jaw becomes the three-finger base d)
        original = jacquard.ground_truth(image_id).rectangles
        assert sample.directional and 0 < len(sample.rectangles) <= 2 * len(original)
        for r in sample.rectangles:
            same = np.abs(original[:, [0, 1, 3]] - r[[0, 1, 3]]).max(axis=1) < 1e-3
            assert (same & (_angle_error(original[:, 2], r[2], math.pi) < 1e-3)).any()
        # and the written label is the region label of those directional rectangles
        again = label_from_rectangles(sample.rectangles, sample.image.shape[:2], True)
        np.testing.assert_array_equal(sample.label.confidence, again.confidence)


def _gt_predictions(dataset, rotation):
    """Per image, the ground-truth rectangle with jaw nearest the base d = 40, as a triangle."""
    predictions = {}
    for image_id in dataset.image_ids:
        rects = dataset.ground_truth(image_id).rectangles
        x, y, angle, opening, _ = rects[np.argmin(np.abs(rects[:, 4] - 40))]
        theta = (angle + rotation) % (2 * math.pi)
        predictions[image_id] = [TriangleGrasp(x, y, theta, opening, score=1.0)]
    return predictions


def test_real_jacquard_eval_predictions_cli(jacquard, jacquard_samples, tmp_path):
    spec = f"jacquard:{jacquard_samples}"
    results = {}
    for name, rotation in (("same", 0.0), ("rotated", math.pi / 2)):
        predictions = _gt_predictions(jacquard, rotation)
        pred = write_predictions(tmp_path / f"{name}.json", predictions)
        argv = ["eval-predictions", "--predictions", str(pred), "--data", spec]
        assert main([*argv, "--json", str(tmp_path / f"{name}_out.json")]) == 0
        results[name] = json.loads((tmp_path / f"{name}_out.json").read_text())
    assert results["same"]["settings"]["angle_mode"] == "symmetric"
    assert results["same"]["accuracy"] == 1.0
    assert results["same"]["num_images"] == len(jacquard)
    # rotated by 90 degrees: wrong, except where the data has a perpendicular grasp at that spot
    # (the football, the figure): check each such success against the ground truth directly
    rotated = results["rotated"]
    assert rotated["accuracy"] < 0.5
    for image_id, ok in rotated["per_image"].items():
        if not ok:
            continue
        grasp = predictions[image_id][0]
        rects = jacquard.ground_truth(image_id).rectangles
        near = np.hypot(rects[:, 0] - grasp.x, rects[:, 1] - grasp.y) < grasp.width
        assert (_angle_error(rects[near, 2], grasp.theta, math.pi) < math.radians(30)).any()


# --------------------------------------------------------------------------------------------
# Bad input: a clear message naming the file, the line and the expected form; exit code 2


def _eval_error(tmp_path, spec, capsys):
    pred = write_predictions(tmp_path / "pred.json", {})
    assert main(["eval-predictions", "--predictions", str(pred), "--data", spec]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("sgdn eval-predictions: error: ")
    return err


def test_bad_cornell_line(tmp_path, capsys):
    import cv2

    root = tmp_path / "BAD"
    (root / "01").mkdir(parents=True)
    cv2.imwrite(str(root / "01" / "pcd0100r.png"), np.zeros((8, 8, 3), np.uint8))
    (root / "01" / "pcd0100cpos.txt").write_text("1 2\n3 4\n5 x\n7 8\n")
    err = _eval_error(tmp_path, f"cornell:{root}", capsys)
    assert "pcd0100cpos.txt:3" in err and "expected 'x y'" in err and "'5 x'" in err


def test_bad_jacquard_field_count(tmp_path, capsys):
    (tmp_path / "BAD" / "h").mkdir(parents=True)
    (tmp_path / "BAD" / "h" / "0_h_grasps.txt").write_bytes(b"1;2;3;4;5\r\n1;2;3;4\r\n")
    err = _eval_error(tmp_path, f"jacquard:{tmp_path / 'BAD'}", capsys)
    assert "0_h_grasps.txt:2" in err and "x;y;theta;opening;jaws" in err


def test_bad_label_line(tmp_path, capsys):
    import cv2

    (tmp_path / "BAD").mkdir()
    cv2.imwrite(str(tmp_path / "BAD" / "ar.png"), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "BAD" / "aLabel.txt").write_text("1 2 3\n1 2 0.5 3.6 4 9\n")
    err = _eval_error(tmp_path, f"sgdn:{tmp_path / 'BAD'}", capsys)
    assert "aLabel.txt:2" in err and "'row col theta1 theta2 width'" in err


@pytest.mark.parametrize(
    ("fmt", "expected"),
    [
        ("cornell", "pcd0100cpos.txt"),
        ("jacquard", "<k>_<hash>_grasps.txt"),
        ("sgdn", "<id>Label.txt"),
        ("synth", "synth.json"),
    ],
)
def test_empty_folder(tmp_path, capsys, fmt, expected):
    (tmp_path / "empty").mkdir()
    err = _eval_error(tmp_path, f"{fmt}:{tmp_path / 'empty'}", capsys)
    assert str(tmp_path / "empty") in err and expected in err


# --------------------------------------------------------------------------------------------
# Command-line messages


def test_train_messages_name_the_stop_reason():
    from sgdn.config import load_config
    from sgdn.train.trainer import _summary_line, describe_run

    root = Path(__file__).resolve().parents[1]
    cfg = load_config(root / "configs" / "cpu_small.yaml", ["train.epochs=3"])
    summary = {"epochs_completed": 3, "stopped": "epochs", "best_accuracy": 0.5, "best_epoch": 2}
    assert describe_run(summary, cfg, "runs/x") == (
        "done: 3 epochs in runs/x (train.epochs=3); best validation accuracy 50.0% at epoch 2"
    )
    cfg = load_config(root / "configs" / "cpu_small.yaml", ["train.max_minutes=6.5"])
    summary.update(stopped="max_minutes", epochs_completed=2, best_epoch=None)
    text = describe_run(summary, cfg, "runs/x")
    assert "stopped by the time budget train.max_minutes=6.5" in text and "(epochs)" not in text
    assert text.endswith("no validation ran")
    row = {"epoch": 4, "train_total": 1.0, "train_confidence": 0.5, "train_angle": 0.3}
    row.update(train_width=0.2, train_direction=0.1, lr=1e-3, samples_per_s=10.0, seconds=1.0)
    assert _summary_line(row, 1000).startswith("epoch 4/1000  loss")
    assert _summary_line(row, 1000, "2.1/6.5 min").startswith("epoch 4 (time budget 2.1/6.5 min)")


def test_tilted_table_is_not_an_obstacle():
    """Jacquard's camera sees the table as a depth ramp (1.43-1.57 m): measured against the
    median depth, half the table used to become OBSTACLE and relabel dropped most grasps."""
    from sgdn.data.labeller import OBSTACLE, occupancy_from

    rows, cols = np.indices((64, 64))
    depth = (1.43 + 0.14 * cols / 63 + 0.01 * rows / 63).astype(np.float32)
    mask = np.zeros((64, 64), np.uint8)
    mask[20:30, 20:30] = 255
    depth[19:31, 19:31] -= 0.05  # the object, one pixel wider than its mask (edge pixels)
    depth[50:54, 50:54] -= 0.05  # a real obstacle off the mask
    occupancy = occupancy_from(mask, depth)
    assert (occupancy[mask > 0] == 1).all()
    assert set(np.unique(occupancy[occupancy < 1])) == {0, OBSTACLE}
    np.testing.assert_array_equal(np.argwhere(occupancy == OBSTACLE).min(0), [50, 50])
    assert (occupancy == OBSTACLE).sum() == 16


def test_relabel_gripper_flags_scale_the_gripper_to_the_image(jacquard):
    """At 1024 px the paper's 150 px stroke cannot close around a phone; a scaled gripper can."""
    from sgdn.cli import build_parser
    from sgdn.data.relabel import relabel_sample
    from sgdn.gripper import GripperPixels

    args = build_parser().parse_args(
        ["relabel", "--data", "x:y", "--out", "z", "--max-opening-px", "450", "--base-px", "120",
         "--finger-radius-px", "9"]
    )  # fmt: skip
    assert (args.max_opening_px, args.base_px, args.finger_radius_px) == (450, 120, 9)
    gripper = GripperPixels(base_px=120, max_opening_px=450, finger_radius_px=9)
    phone = next(i for i, image_id in enumerate(jacquard.image_ids) if "1d7830c5" in image_id)
    sample = jacquard[phone]
    assert sample.rectangles[:, 3].min() > 150  # every Jacquard grasp of it opens wider
    assert relabel_sample(sample, "both").label.num_pixels == 0
    assert relabel_sample(sample, "both", gripper).label.num_pixels > 0
