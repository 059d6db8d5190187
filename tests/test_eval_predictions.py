"""``sgdn eval-predictions`` end to end on a Cornell-format folder written by the test."""

import json
import math

import numpy as np
import pytest

from sgdn.cli import main
from sgdn.data.cornell import CornellDataset, read_cornell_rectangles
from sgdn.geometry import GraspRectangle, TriangleGrasp
from sgdn.predictions import read_predictions, write_predictions


def write_cornell(root, rects_by_id, nan_rects=0):
    """Cornell layout: 01/pcd0100r.png + cpos/cneg, 4 'x y' lines per rectangle."""
    import cv2

    folder = root / "01"
    folder.mkdir(parents=True)
    for image_id, rects in rects_by_id.items():
        cv2.imwrite(str(folder / f"{image_id}r.png"), np.zeros((480, 640, 3), np.uint8))
        lines = []
        for r in rects:
            lines += [f"{x:.3f} {y:.3f}  " for x, y in GraspRectangle(*r).to_cornell_corners()]
        for _ in range(nan_rects):
            lines += ["NaN NaN", "1 2", "3 4", "5 6"]
        (folder / f"{image_id}cpos.txt").write_text("\n".join(lines) + "\n")
        (folder / f"{image_id}cneg.txt").write_text("")
    return root


@pytest.fixture()
def cornell(tmp_path):
    rects = {
        "pcd0100": [(300, 200, 0.0, 60, 20)],
        "pcd0101": [(100, 100, math.radians(45), 50, 20), (400, 300, 0.2, 40, 15)],
        "pcd0102": [(320, 240, -1.2, 70, 25)],
    }
    return write_cornell(tmp_path / "cornell", rects, nan_rects=1)


def test_reader_drops_and_counts_nan_rectangles(cornell):
    rects, dropped = read_cornell_rectangles(cornell / "01" / "pcd0101cpos.txt")
    assert rects.shape == (2, 5) and dropped == 1
    ds = CornellDataset(cornell)
    assert ds.image_ids == ["pcd0100", "pcd0101", "pcd0102"]
    assert ds.num_dropped_rectangles == 3
    sample = ds[0]
    assert sample.image.shape == (480, 640, 3) and sample.image_id == "pcd0100"


def test_reader_names_file_and_line(tmp_path):
    bad = tmp_path / "pcd0100cpos.txt"
    bad.write_text("1 2\n3 four\n")
    with pytest.raises(ValueError, match=r"pcd0100cpos.txt:2"):
        read_cornell_rectangles(bad)
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="pcd0100cpos.txt"):
        CornellDataset(tmp_path / "empty")


def test_eval_predictions_cli(cornell, tmp_path):
    predictions = {
        "pcd0100": [TriangleGrasp(302, 201, math.pi + 0.1, 58, score=0.9)],  # correct (mod pi)
        "pcd0101": [
            TriangleGrasp(10, 10, 0, 50, score=0.95),  # wrong, ranked first
            TriangleGrasp(100, 100, math.radians(40), 50, score=0.5),  # right, ranked second
        ],
        # pcd0102 has no prediction: counted as failure
    }
    pred_path = write_predictions(tmp_path / "pred.json", predictions)
    out = tmp_path / "out.json"

    def score(*flags: str) -> dict:
        args = ["--predictions", str(pred_path), "--data", f"cornell:{cornell}", "--json", str(out)]
        assert main(["eval-predictions", *args, *flags]) == 0
        return json.loads(out.read_text())

    result = score()
    assert result["per_image"] == {"pcd0100": True, "pcd0101": False, "pcd0102": False}
    assert result["accuracy"] == pytest.approx(1 / 3)
    assert result["num_images"] == 3 and result["num_correct"] == 1
    assert result["settings"]["angle_mode"] == "symmetric"
    assert result["num_dropped_ground_truth"] == 3

    result = score("--top-k", "2", "--iou", "raster")
    assert result["num_correct"] == 2 and result["settings"]["iou"] == "raster"

    # directional comparison: the pcd0100 prediction points the other way
    result = score("--angle-mode", "directional")
    assert result["per_image"]["pcd0100"] is False


def test_eval_predictions_bad_inputs(cornell, tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text('{"images": [{"id": "pcd0100"}]}')
    assert (
        main(["eval-predictions", "--predictions", str(bad), "--data", f"cornell:{cornell}"]) == 2
    )
    assert "images[0]" in capsys.readouterr().err
    good = write_predictions(tmp_path / "good.json", {"pcd0100": []})
    assert main(["eval-predictions", "--predictions", str(good), "--data", "nope:/x"]) == 2
    assert "known" in capsys.readouterr().err


def test_predictions_round_trip_and_nan_dropped(tmp_path):
    preds = {"a": [TriangleGrasp(1, 2, 3, 4, score=0.5)], "b": []}
    path = write_predictions(tmp_path / "p.json", preds)
    assert read_predictions(path) == (preds, 0)
    path.write_text(
        json.dumps(
            {
                "images": [
                    {
                        "id": "a",
                        "grasps": [
                            {"x": 1, "y": 2, "theta": 0.1, "width": 4},
                            {"x": float("nan"), "y": 2, "theta": 0, "width": 4},
                        ],
                    }
                ]
            }
        )
    )
    with pytest.warns(UserWarning, match="dropped 1"):
        loaded, dropped = read_predictions(path)
    assert dropped == 1 and len(loaded["a"]) == 1
