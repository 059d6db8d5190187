"""Hostile but realistic use of every command: each case ends with a one-line error naming the
file or setting and what was expected (exit 2), or with the good part done and the bad part
named (exit 1), or with a correct result. Never a traceback, never exit 0 on a failure, never a
run overwritten or a non-finite model written."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from conftest import write_tiny_checkpoint
from sgdn.cli import main

SIZE = 64
CPU_SMALL = Path(__file__).resolve().parents[1] / "configs" / "cpu_small.yaml"
TINY_TRAIN = [
    "--config", str(CPU_SMALL), "--no-progress", "model.backbone=resnet18", "model.num_angle_bins=12",
    f"model.input_size={SIZE}", f"data.augment.crop_size={SIZE}", "model.aspp_channels=8",
    "model.low_level_channels=8", "model.head_channels=8", "train.batch_size=2",
    "train.max_steps_per_epoch=1", "train.num_workers=0", "train.device=cpu", "train.epochs=1",
]  # fmt: skip


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return write_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", 12, seed=0)


@pytest.fixture(scope="module")
def cornell(tmp_path_factory):
    """Four synthetic scenes in Cornell's layout (pcd0100r.png ... with cpos.txt)."""
    out = tmp_path_factory.mktemp("cornell") / "data"
    assert (
        main(["synth", "--out", str(out), "--num", "4", "--size", "64", "--format", "cornell"]) == 0
    )
    return out


def run(capsys, *args) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``sgdn ARGS`` (an escaping exception fails the test)."""
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def error_of(capsys, *args) -> str:
    code, _, err = run(capsys, *args)
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err  # one line
    return err


# --- data loss and silent wrong results -----------------------------------------------------


def test_train_refuses_a_finished_run_unless_resume_or_overwrite(tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--data", "synth:6:0:64", "--out", str(out), *TINY_TRAIN]) == 0
    before = (out / "checkpoints" / "last.pt").stat().st_mtime_ns
    err = error_of(capsys, "train", "--data", "synth:6:0:64", "--out", out, *TINY_TRAIN)
    assert "not empty" in err and "--resume" in err and "--overwrite" in err
    assert (out / "checkpoints" / "last.pt").stat().st_mtime_ns == before
    events = list((out / "tensorboard").iterdir())
    args = ["train", "--data", "synth:6:0:64", "--out", out, "--overwrite", *TINY_TRAIN]
    assert run(capsys, *args)[0] == 0
    assert not set(events) & set((out / "tensorboard").iterdir())  # old events gone


def test_a_run_stopped_by_a_bad_argument_can_be_run_again(tmp_path, capsys):
    out = tmp_path / "run"
    bad = ["train", "--data", "synth:6:0:64", "--out", out, *TINY_TRAIN, "data.train_repeats=[1,1]"]
    assert "train_repeats" in error_of(capsys, *bad)  # after the outputs were checked
    assert not [p for p in out.rglob("*") if not p.is_dir()]
    assert run(capsys, "train", "--data", "synth:6:0:64", "--out", out, *TINY_TRAIN)[0] == 0


def test_a_diverging_run_stops_and_writes_no_non_finite_checkpoint(tmp_path, capsys, monkeypatch):
    step = torch.optim.Adam.step

    def blow_up(self, *args, **kwargs):  # weights that grow past float32 (train.lr <= 10 here)
        result = step(self, *args, **kwargs)
        with torch.no_grad():
            for group in self.param_groups:
                for param in group["params"]:
                    param.mul_(1e30)
        return result

    monkeypatch.setattr(torch.optim.Adam, "step", blow_up)
    out = tmp_path / "run"
    args = ["train", "--data", "synth:6:0:64", "--out", out, *TINY_TRAIN]
    err = error_of(capsys, *args, "train.epochs=3", "train.max_steps_per_epoch=2")
    assert "non-finite" in err
    for path in (out / "checkpoints").glob("*.pt"):
        state = torch.load(path, weights_only=True)
        assert all(
            torch.isfinite(t).all() for t in state["model"].values() if t.is_floating_point()
        )


def test_non_finite_weights_are_refused_on_load(checkpoint, tmp_path, capsys):
    state = torch.load(checkpoint, weights_only=True)
    next(t for t in state["model"].values() if t.is_floating_point()).fill_(float("nan"))
    bad = tmp_path / "nan.pt"
    torch.save(state, bad)
    err = error_of(capsys, "predict", "--checkpoint", bad, bad, "--out", tmp_path / "o")
    assert "not finite" in err and str(bad) in err


def test_predict_skips_unreadable_images_and_finishes_the_rest(checkpoint, tmp_path, capsys):
    folder = tmp_path / "images"
    folder.mkdir()
    cv2.imwrite(str(folder / "good.png"), np.full((48, 64, 3), 120, np.uint8))
    (folder / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"not really")
    code, out, _ = run(
        capsys, "predict", "--checkpoint", checkpoint, folder, "--out", tmp_path / "o"
    )
    assert code == 1 and "broken.png: skipped" in out and "skipped 1 of 2" in out
    written = json.loads((tmp_path / "o" / "predictions.json").read_text())
    assert [i["id"] for i in written["images"]] == ["good"]


def test_predict_names_cornell_images_as_the_loader_does(checkpoint, cornell, tmp_path, capsys):
    out = tmp_path / "pred"
    folder = cornell / "01"
    assert (
        run(
            capsys, "predict", "--checkpoint", checkpoint, folder, "--out", out, "--threshold", "0"
        )[0]
        == 0
    )
    ids = {i["id"] for i in json.loads((out / "predictions.json").read_text())["images"]}
    assert ids == {"pcd0100", "pcd0101", "pcd0102", "pcd0103"}
    code, _, _ = run(capsys, "eval-predictions", "--predictions", out / "predictions.json",
                  "--data", f"cornell:{cornell}")  # fmt: skip
    assert code == 0


def test_prediction_ids_that_match_no_image_are_an_error(cornell, tmp_path, capsys):
    pred = tmp_path / "p.json"
    grasp = {"x": 1, "y": 2, "theta": 0, "width": 9}
    pred.write_text(json.dumps({"images": [{"id": "pcd0100r", "grasps": [grasp]}]}))
    err = error_of(
        capsys, "eval-predictions", "--predictions", pred, "--data", f"cornell:{cornell}"
    )
    assert "match no image" in err and "pcd0100r" in err


@pytest.mark.parametrize(
    ("grasp", "expected"),
    [({"x": 1, "y": 2, "theta": 0, "width": "12.0"}, "width must be a number, got the string"),
     ({"x": True, "y": 2, "theta": 0, "width": 12}, "x must be a number, got a bool")],
)  # fmt: skip
def test_prediction_values_that_are_not_numbers_are_named(
    cornell, tmp_path, capsys, grasp, expected
):
    pred = tmp_path / "p.json"
    pred.write_text(json.dumps({"images": [{"id": "pcd0100", "grasps": [grasp]}]}))
    err = error_of(
        capsys, "eval-predictions", "--predictions", pred, "--data", f"cornell:{cornell}"
    )
    assert expected in err and "images[0].grasps[0]" in err


def test_duplicate_prediction_ids_are_an_error(cornell, tmp_path, capsys):
    pred = tmp_path / "p.json"
    entry = {"id": "pcd0100", "grasps": []}
    pred.write_text(json.dumps({"images": [entry, entry]}))
    err = error_of(
        capsys, "eval-predictions", "--predictions", pred, "--data", f"cornell:{cornell}"
    )
    assert "repeats the id 'pcd0100'" in err


def test_images_without_ground_truth_are_counted_and_reported(cornell, tmp_path, capsys):
    import shutil

    data = tmp_path / "cornell"
    shutil.copytree(cornell, data)
    (data / "01" / "pcd0101cpos.txt").write_text("")
    pred = tmp_path / "p.json"
    pred.write_text(json.dumps({"images": []}))
    code, _, err = run(capsys, "eval-predictions", "--predictions", pred, "--data", f"cornell:{data}",
                    "--json", tmp_path / "r.json")  # fmt: skip
    assert code == 0 and "1 images of" in err and "no ground-truth grasp" in err
    assert json.loads((tmp_path / "r.json").read_text())["empty_ground_truth"] == ["pcd0101"]


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["predict", "--threshold", "nan"], "detect.confidence_threshold must be in [0, 1)"),
        (["predict", "--threshold", "2"], "detect.confidence_threshold must be in [0, 1)"),
        (["eval", "--data", "synth:4:0:64", "--iou-threshold", "2"], "IoU threshold"),
        (["eval", "--data", "synth:4:0:64", "--angle-threshold", "-1"], "angle threshold"),
        (["eval", "--data", "synth:4:0:64", "--batch-size", "0"], "batch size must be >= 1"),
    ],
)
def test_out_of_range_detection_settings(checkpoint, tmp_path, capsys, args, expected):
    command, *rest = args
    extra = [checkpoint, "--out", tmp_path / "o"] if command == "predict" else []
    err = error_of(capsys, command, "--checkpoint", checkpoint, *rest, *extra)
    assert expected in err


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["synth", "--num", "2", "--wall-prob", "7"], "wall_prob is a probability"),
        (["relabel", "--data", "synth:2:0:64", "--base-px", "-5"], "base_px must be > 0"),
        (["relabel", "--data", "synth:2:0:64", "--limit", "0"], "limit must be >= 1"),
        (["relabel", "--data", "synth:2:0:64", "--limit", "-2"], "limit must be >= 1"),
    ],
)
def test_out_of_range_data_settings(tmp_path, capsys, args, expected):
    err = error_of(capsys, *args, "--out", tmp_path / "o")
    assert expected in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("override", "expected"),
    [("train.max_steps_per_epoch=0", "max_steps_per_epoch must be >= 1"),
     ("train.lr=-1", "train.lr must be > 0"),
     ("detect.confidence_threshold=1.5", "detect.confidence_threshold must be")],
)  # fmt: skip
def test_out_of_range_training_settings(tmp_path, capsys, override, expected):
    err = error_of(
        capsys, "train", "--data", "synth:4", "--out", tmp_path / "r", *TINY_TRAIN, override
    )
    assert expected in err


def test_a_failed_write_leaves_no_half_written_folder(tmp_path):
    from sgdn.data.synth import SynthConfig, SynthDataset
    from sgdn.data.writers import write_dataset

    class Breaks(SynthDataset):
        def __getitem__(self, index):
            if index == 2:
                raise KeyboardInterrupt  # killed half-way
            return super().__getitem__(index)

    with pytest.raises(KeyboardInterrupt):
        write_dataset(Breaks(4, 0, SynthConfig(image_size=64)), tmp_path / "out")
    assert list(tmp_path.iterdir()) == []


# --- tracebacks that became messages --------------------------------------------------------


def test_unwritable_outputs_are_named_before_any_work(checkpoint, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    err = error_of(capsys, "bench", "--checkpoint", checkpoint, "--json", blocker / "r.json",
                   "--batch-sizes", "1", "--iterations", "1")  # fmt: skip
    assert "is a file, not a folder" in err
    err = error_of(
        capsys, "export", "--checkpoint", checkpoint, "--format", "onnx", "--out", tmp_path
    )
    assert "is a folder" in err


def test_paths_of_the_wrong_kind(checkpoint, tmp_path, capsys):
    err = error_of(capsys, "predict", "--checkpoint", tmp_path, checkpoint, "--out", tmp_path / "o")
    assert "is a folder; expected a checkpoint file" in err
    empty = tmp_path / "empty.pt"
    empty.write_bytes(b"")
    assert "empty" in error_of(capsys, "export", "--checkpoint", empty, "--format", "onnx",
                               "--out", tmp_path / "m.onnx")  # fmt: skip


def test_bad_depth_and_camera_files(checkpoint, tmp_path, capsys):
    cv2.imwrite(str(tmp_path / "a.png"), np.full((48, 64, 3), 100, np.uint8))
    camera = tmp_path / "camera.yaml"
    camera.write_text("fx: [1, 2\n")
    err = error_of(capsys, "predict", "--checkpoint", checkpoint, tmp_path / "a.png", "--out",
                   tmp_path / "o", "--depth", tmp_path / "a.png", "--intrinsics", camera)  # fmt: skip
    assert "not a JSON/YAML camera file" in err and "camera.yaml" in err
    camera.write_text("fx: 300\nfy: 300\ncx: 32\ncy: 24\n")
    garbage = tmp_path / "d.npy"
    garbage.write_bytes(b"garbage")
    code, _, _ = run(capsys, "predict", "--checkpoint", checkpoint, tmp_path / "a.png", "--out",
                  tmp_path / "o", "--depth", garbage, "--intrinsics", camera)  # fmt: skip
    assert code == 1  # the image is skipped, named, and the run finishes


def test_a_checkpoint_whose_config_does_not_fit_its_weights(checkpoint, tmp_path, capsys):
    state = torch.load(checkpoint, weights_only=True)
    state["config"]["model"]["num_angle_bins"] = 120
    bad = tmp_path / "k120.pt"
    torch.save(state, bad)
    err = error_of(
        capsys, "export", "--checkpoint", bad, "--format", "onnx", "--out", tmp_path / "m.onnx"
    )
    assert "predictor.angle" in err and "num_angle_bins=120" in err


def test_bench_settings_and_interrupted_training(checkpoint, tmp_path, capsys, monkeypatch):
    assert "--iterations" in error_of(
        capsys, "bench", "--checkpoint", checkpoint, "--iterations", "0"
    )
    assert "HEIGHTxWIDTH" in error_of(
        capsys, "bench", "--checkpoint", checkpoint, "--image-size", "64"
    )
    import sgdn.train

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(sgdn.train, "fit", interrupted)
    code, _, err = run(capsys, "train", "--data", "synth:4", "--out", tmp_path / "r", *TINY_TRAIN)
    assert code == 130 and f"resume with: sgdn train --resume {tmp_path / 'r'}" in err


def test_small_things(checkpoint, tmp_path, capsys):
    # 1e-4 without a dot is a number, and overrides may follow options
    out = tmp_path / "r"
    args = ["train", "--data", "synth:6:0:64", "--out", out, *TINY_TRAIN[:6], "train.lr=1e-4"]
    assert run(capsys, *args, "--no-progress", *TINY_TRAIN[6:])[0] == 0
    # asking for CUDA where there is none names the option that was used
    if not torch.cuda.is_available():
        err = error_of(capsys, "predict", "--checkpoint", checkpoint, checkpoint, "--out",
                       tmp_path / "o", "--device", "cuda")  # fmt: skip
        assert "train.device" not in err and "no CUDA device" in err
    # a label file that is not text is named
    from sgdn.data.labels import read_label_file

    label = tmp_path / "xLabel.txt"
    label.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ValueError, match="xLabel.txt: not a label file"):
        read_label_file(label, (10, 10))


def test_outputs_follow_the_umask_and_temporaries_are_cleaned(tmp_path):
    from sgdn.io import atomic_write_text, remove_stale_temporaries

    old = os.umask(0o022)
    try:
        path = atomic_write_text(tmp_path / "f.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644
    (tmp_path / ".last.pt.abc123.tmp").write_bytes(b"half a checkpoint")
    assert [p.name for p in remove_stale_temporaries(tmp_path)] == [".last.pt.abc123.tmp"]
