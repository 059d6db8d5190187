"""sgdn predict / eval / export / bench on a tiny random-weight checkpoint."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from conftest import write_tiny_checkpoint
from sgdn.cli import main

SIZE = 64


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A resnet18 k=36 model at 64 px with random weights."""
    return write_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", 36, seed=0, size=SIZE)


def write_image(path, height=80, width=96, seed=0):
    rng = np.random.default_rng(seed)
    cv2.imwrite(str(path), rng.integers(0, 255, (height, width, 3), dtype=np.uint8))
    return path


def test_predict_writes_json_overlay_and_poses(checkpoint, tmp_path):
    images = tmp_path / "images"
    images.mkdir()
    write_image(images / "a.png")
    write_image(images / "b.jpg", seed=1)
    depth_dir = tmp_path / "depth"
    depth_dir.mkdir()
    for name in ("a", "b"):
        np.save(depth_dir / f"{name}.npy", np.full((80, 96), 0.7, np.float32))
    intrinsics = tmp_path / "camera.json"
    intrinsics.write_text(json.dumps({"fx": 300, "fy": 300, "cx": 48, "cy": 40}))
    out = tmp_path / "out"
    code = main(
        [
            "predict",
            "--checkpoint",
            str(checkpoint),
            str(images),
            "--out",
            str(out),
            "--depth",
            str(depth_dir),
            "--intrinsics",
            str(intrinsics),
            "--top-k",
            "3",
            "--threshold",
            "0.0",
        ]
    )
    assert code == 0
    for name in ("a", "b"):
        record = json.loads((out / f"{name}.json").read_text())
        assert 1 <= len(record["grasps"]) <= 3
        assert len(record["poses"]) == len(record["grasps"])
        assert record["poses"][0]["position"][2] == pytest.approx(0.7)
        assert {"x", "y", "theta", "width", "score"} <= set(record["grasps"][0])
        overlay = cv2.imread(str(out / f"{name}_overlay.png"))
        assert overlay.shape[0] == 3 * 80 and overlay.shape[1] > 3 * 96  # small: zoomed x3
    pred = json.loads((out / "predictions.json").read_text())
    assert sorted(e["id"] for e in pred["images"]) == ["a", "b"]


def test_predict_errors_are_user_errors(checkpoint, tmp_path, capsys):
    code = main(
        [
            "predict",
            "--checkpoint",
            str(checkpoint),
            str(tmp_path / "nope.png"),
            "--out",
            str(tmp_path / "o"),
        ]
    )
    assert code == 2 and "no such image" in capsys.readouterr().err
    image = write_image(tmp_path / "x.png")
    code = main(
        [
            "predict",
            "--checkpoint",
            str(checkpoint),
            str(image),
            "--out",
            str(tmp_path / "o"),
            "--depth",
            str(image),
        ]
    )
    assert code == 2 and "--intrinsics" in capsys.readouterr().err


def write_cornell(root, num=4):
    """A Cornell-layout folder: 01/pcd01NNr.png with one rectangle per image."""
    folder = root / "01"
    folder.mkdir(parents=True)
    for i in range(num):
        write_image(folder / f"pcd01{i:02d}r.png", seed=i)
        cx, cy = 40 + 3 * i, 40
        corners = [(cx - 15, cy - 5), (cx + 15, cy - 5), (cx + 15, cy + 5), (cx - 15, cy + 5)]
        (folder / f"pcd01{i:02d}cpos.txt").write_text("".join(f"{x} {y}\n" for x, y in corners))
    return root


def test_eval_json_failures_and_predictions_rescore(checkpoint, tmp_path, capsys):
    data = f"cornell:{write_cornell(tmp_path / 'cornell')}"
    out = tmp_path / "eval.json"
    pred = tmp_path / "pred.json"
    failures = tmp_path / "failures"
    code = main(
        ["eval", "--checkpoint", str(checkpoint), "--data", data, "--split", "all",
         "--json", str(out), "--failures", str(failures), "--predictions-out", str(pred),
         "--threshold", "0.0", "--iou-threshold", "0.0", "--angle-threshold", "180"]
    )  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert "accuracy" in printed and "fps" in printed
    result = json.loads(out.read_text())
    assert {"accuracy", "num_images", "num_correct", "per_image", "settings"} <= set(result)
    assert result["num_images"] == 4 and result["num_angle_bins"] == 36
    assert (result["sigma"], result["min_opening_px"]) == (0.0, 0.0)  # the decoding it scored
    wrong = [i for i, ok in result["per_image"].items() if not ok]
    assert sorted(p.stem for p in failures.glob("*.png")) == sorted(wrong)
    rescore = tmp_path / "rescore.json"
    main(["eval-predictions", "--predictions", str(pred), "--data", data, "--json", str(rescore),
          "--iou-threshold", "0.0", "--angle-threshold", "180"])  # fmt: skip
    assert json.loads(rescore.read_text())["per_image"] == result["per_image"]
    code = main(["eval", "--checkpoint", str(checkpoint), "--data", data, "--json", str(out)])
    assert code == 0 and json.loads(out.read_text())["num_images"] == 1  # 25 % of 4 held out


def test_bench_reports_latency_memory_and_environment(checkpoint, tmp_path, capsys):
    out = tmp_path / "bench.json"
    code = main(
        ["bench", "--checkpoint", str(checkpoint), "--batch-sizes", "1,2", "--warmup", "1",
         "--iterations", "2", "--image-size", "48x80", "--top-k", "5", "--json", str(out)]
    )  # fmt: skip
    assert code == 0
    report = json.loads(out.read_text())
    assert {"device", "dtype", "threads", "torch_version"} <= set(report)
    assert [r["batch_size"] for r in report["results"]] == [1, 2]
    for r in report["results"]:
        for part in ("network", "end_to_end", "peaks"):
            assert 0 < r[part]["p50_ms"] <= r[part]["p95_ms"] + 1e-9
            assert r[part]["images_per_s"] > 0
        assert r["peak_memory_mb"] > 0
    assert "img/s" in capsys.readouterr().out
    assert main(["bench", "--checkpoint", str(checkpoint), "--batch-sizes", "0"]) == 2


def test_bench_takes_a_shipped_model_by_name(tmp_path):
    out = tmp_path / "bench.json"
    args = ["bench", "--model", "tabletop-small", "--batch-sizes", "1", "--warmup", "0",
            "--iterations", "1", "--image-size", "48x64", "--json", str(out)]  # fmt: skip
    assert main(args) == 0
    report = json.loads(out.read_text())
    assert report["results"][0]["end_to_end"]["images_per_s"] > 0
    assert main(["bench", "--model", "no-such-model", "--batch-sizes", "1"]) == 2


def test_predict_video_writes_an_annotated_mp4_and_a_json_line_per_frame(
    checkpoint, tmp_path, capsys
):
    video = tmp_path / "in.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (96, 80))
    rng = np.random.default_rng(0)
    for _ in range(7):
        writer.write(rng.integers(0, 255, (80, 96, 3), dtype=np.uint8))
    writer.release()
    out = tmp_path / "out"
    args = ["predict", "--checkpoint", str(checkpoint), "--video", str(video), "--out", str(out)]
    assert main([*args, "--threshold", "0", "--top-k", "2"]) == 0
    lines = [json.loads(line) for line in (out / "frames.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in lines] == list(range(7))
    assert all(1 <= len(r["grasps"]) <= 2 and "base" in r["grasps"][0] for r in lines)
    written = cv2.VideoCapture(str(out / "video.mp4"))
    assert int(written.get(cv2.CAP_PROP_FRAME_COUNT)) == 7
    assert "frames/s" in capsys.readouterr().out
    assert main([*args[:3], "--video", str(tmp_path / "none.mp4"), "--out", str(out)]) == 2


def test_predict_takes_a_minimum_opening(checkpoint, tmp_path):
    """``--min-opening PX`` opens every grasp at least PX network-input pixels (default: the
    checkpoint's detect.min_opening_px, 0 here); the tiny model's centre crop keeps the image's
    scale, so here they are original pixels too (the decoder's test maps other scales)."""
    image = write_image(tmp_path / "a.png")
    widths = {}
    for floor in (None, 400.0):
        out = tmp_path / f"out-{floor}"
        extra = [] if floor is None else ["--min-opening", str(floor)]
        args = ["predict", "--checkpoint", str(checkpoint), str(image), "--out", str(out)]
        assert main([*args, "--top-k", "3", "--threshold", "0.0", *extra]) == 0
        widths[floor] = [g["width"] for g in json.loads((out / "a.json").read_text())["grasps"]]
    assert widths[None] and max(widths[None]) < 400  # a random 64 px net: far narrower
    assert widths[400.0] == pytest.approx([400.0] * len(widths[None]))


def test_eval_predict_and_bench_take_test_time_averaging(checkpoint, tmp_path):
    data = f"cornell:{write_cornell(tmp_path / 'cornell')}"
    out = tmp_path / "eval.json"
    common = ["--data", data, "--split", "all", "--threshold", "0.0"]
    assert main(["eval", "--checkpoint", str(checkpoint), *common, "--json", str(out)]) == 0
    plain = json.loads(out.read_text())
    assert plain["tta"] == "none"
    args = ["eval", "--checkpoint", str(checkpoint), *common, "--json", str(out), "--tta", "rot4"]
    assert main(args) == 0
    averaged = json.loads(out.read_text())
    assert averaged["tta"] == "rot4" and averaged["num_images"] == plain["num_images"] == 4
    image = write_image(tmp_path / "a.png")
    grasps = {
        mode: _best_grasp(checkpoint, image, tmp_path, "--tta", mode) for mode in ("none", "d4")
    }
    assert grasps["none"] != grasps["d4"]  # a random network: its copies disagree
    results = _bench_results(checkpoint, tmp_path, "--tta", "hflip")
    assert {r["tta"] for r in results} == {"hflip"}


def _best_grasp(checkpoint, image, tmp_path, flag, value) -> dict:
    """The best grasp (PRED.json keys) ``sgdn predict FLAG VALUE`` gives for ``image``."""
    folder = tmp_path / f"pred-{value}"
    run = ["predict", "--checkpoint", str(checkpoint), str(image), "--out", str(folder)]
    assert main([*run, "--threshold", "0.0", flag, value]) == 0
    return json.loads((folder / "a.json").read_text())["grasps"][0]


def _bench_results(checkpoint, tmp_path, *flags) -> list[dict]:
    """The result rows of one tiny ``sgdn bench`` call with ``flags``."""
    report = tmp_path / "bench.json"
    bench = ["bench", "--checkpoint", str(checkpoint), "--batch-sizes", "1", "--warmup", "0",
             "--iterations", "1", "--image-size", "48x80", *flags, "--json", str(report)]  # fmt: skip
    assert main(bench) == 0
    return json.loads(report.read_text())["results"]


def test_eval_and_predict_take_the_point_score(checkpoint, tmp_path):
    data = f"cornell:{write_cornell(tmp_path / 'cornell')}"
    out = tmp_path / "eval.json"
    common = ["--data", data, "--split", "all", "--threshold", "0.0", "--json", str(out)]
    assert main(["eval", "--checkpoint", str(checkpoint), *common]) == 0
    assert json.loads(out.read_text())["point_score"] == "grasp"  # the checkpoint's, the paper's
    assert main(["eval", "--checkpoint", str(checkpoint), *common, "--point-score",
                 "grasp-x-direction"]) == 0  # fmt: skip
    assert json.loads(out.read_text())["point_score"] == "grasp-x-direction"
    image = write_image(tmp_path / "a.png")
    scores = {
        mode: _best_grasp(checkpoint, image, tmp_path, "--point-score", mode)["score"]
        for mode in ("grasp", "grasp-x-direction")
    }
    assert scores["grasp-x-direction"] < scores["grasp"]  # times a probability below 1
    results = _bench_results(checkpoint, tmp_path, "--point-score", "grasp-x-direction")
    assert {r["point_score"] for r in results} == {"grasp-x-direction"}
