"""Hostile use, outputs: nothing a user had is lost (every file renamed into place whole, a
second run into a folder of results refused unless ``--overwrite``, outputs that cannot replace
inputs) and every output is checked before the work, so a bad one fails in a second with one
line (exit 2) instead of after the work."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from conftest import write_tiny_checkpoint
from sgdn.cli import main

CPU_SMALL = Path(__file__).resolve().parents[1] / "configs" / "cpu_small.yaml"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return write_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", 12, seed=0)


def run(capsys, *args) -> tuple[int, str, str]:
    """Exit code, stdout and stderr of ``sgdn ARGS`` (an escaping exception fails the test)."""
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def refused(capsys, *args) -> str:
    """The one-line error of ``sgdn ARGS``, which must stop before any work (nothing printed)."""
    code, out, err = run(capsys, *args)
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert out == "", f"work was done before the refusal: {out}"
    return err


def write_images(folder: Path, *names: str) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    paths = [folder / f"{name}.png" for name in names]
    for path in paths:
        cv2.imwrite(str(path), rng.integers(0, 255, (48, 64, 3), dtype=np.uint8))
    return paths


# --- export ---------------------------------------------------------------------------------


def test_an_interrupted_export_keeps_the_file_it_would_replace(checkpoint, tmp_path, monkeypatch):
    import torch

    from sgdn.detect.export import export_checkpoint

    target = tmp_path / "m.onnx"
    target.write_bytes(b"the earlier model")

    def killed(model, args, path, **kwargs):
        Path(path).write_bytes(b"half a graph")
        Path(f"{path}.data").write_bytes(b"weights")
        raise KeyboardInterrupt  # Ctrl-C inside torch.onnx.export

    monkeypatch.setattr(torch.onnx, "export", killed)
    with pytest.raises(KeyboardInterrupt):
        export_checkpoint(checkpoint, "onnx", target, check=False)
    assert target.read_bytes() == b"the earlier model"
    assert [p.name for p in tmp_path.iterdir()] == ["m.onnx"]  # no partial folder, no .data


def test_an_export_is_one_file_with_its_metadata(checkpoint, tmp_path, capsys):
    from sgdn.detect.export import read_metadata
    from sgdn.detect.onnx_runtime import CONFIG_KEY

    target = tmp_path / "m.onnx"
    target.write_bytes(b"the earlier model")
    (tmp_path / ".m.onnx.partial-999999999-x").mkdir()  # left by a kill -9
    code, out, _ = run(capsys, "export", "--checkpoint", checkpoint, "--format", "onnx",
                       "--out", target, "--no-check")  # fmt: skip
    assert code == 0 and "wrote" in out
    assert [p.name for p in tmp_path.iterdir()] == ["m.onnx"]  # no stale m.onnx.data beside it
    assert CONFIG_KEY in read_metadata(target)


@pytest.mark.parametrize(
    "args, expected",
    [(["--opset", "5"], "writes opsets 18 to 23 (--legacy-onnx writes 11 to 20)"),
     (["--opset", "99"], "writes opsets 18 to 23"),
     (["--opset", "21", "--legacy-onnx"], "--legacy-onnx writes opsets 11 to 20")],
)  # fmt: skip
def test_an_opset_the_exporter_cannot_write_is_refused(
    checkpoint, tmp_path, capsys, args, expected
):
    out = tmp_path / "m.onnx"
    err = refused(capsys, "export", "--checkpoint", checkpoint, "--format", "onnx", "--out", out,
                  *args)  # fmt: skip
    assert expected in err and not out.exists()


# --- predict --------------------------------------------------------------------------------


def test_a_second_predict_into_its_out_is_refused_unless_overwrite(checkpoint, tmp_path, capsys):
    first, second = write_images(tmp_path / "in", "a", "b")
    out = tmp_path / "P"
    predict = ["predict", "--checkpoint", checkpoint, "--out", out, "--no-overlay"]
    assert run(capsys, *predict, first)[0] == 0
    err = refused(capsys, *predict, second)
    assert "pass --overwrite" in err and "predictions.json" in err
    ids = [i["id"] for i in json.loads((out / "predictions.json").read_text())["images"]]
    assert ids == ["a"]  # the first run's results are all still there
    assert run(capsys, *predict, second, "--overwrite")[0] == 0


def test_overwrite_removes_the_earlier_runs_outputs_and_nothing_else(checkpoint, tmp_path, capsys):
    cornell, other, later = write_images(tmp_path / "in", "pcd0100r", "b", "c")
    out = tmp_path / "P"
    write_images(out, "holiday")  # the user's files in --out: never removed
    (out / "notes.json").write_text('{"mine": true}')
    predict = ["predict", "--checkpoint", checkpoint, "--out", out]
    assert run(capsys, *predict, cornell, other)[0] == 0
    record = json.loads((out / "pcd0100r.json").read_text())  # named by the file, the id inside
    assert record["id"] == "pcd0100" and (out / "pcd0100r_overlay.png").is_file()
    (out / "b.json").write_text('{"edited": true}')  # changed since sgdn wrote it: kept
    manifest = json.loads((out / ".sgdn-predict.json").read_text())
    manifest["files"].update({"holiday.png": None, "../outside.json": None})  # not sgdn's names
    (out / ".sgdn-predict.json").write_text(json.dumps(manifest))
    (tmp_path / "outside.json").write_text("{}")
    code, said, _ = run(capsys, *predict, later, "--overwrite")
    assert code == 0 and "removed 4 file(s) of the earlier sgdn predict run" in said
    assert sorted(p.name for p in out.iterdir()) == [
        ".sgdn-predict.json", "b.json", "c.json", "c_overlay.png", "holiday.png", "notes.json",
        "predictions.json",
    ]  # fmt: skip
    assert (tmp_path / "outside.json").exists()
    ids = [i["id"] for i in json.loads((out / "predictions.json").read_text())["images"]]
    assert ids == ["c"]


def write_video(path: Path, frames: int = 3) -> Path:
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10, (64, 48))
    for frame in np.random.default_rng(0).integers(0, 255, (frames, 48, 64, 3), dtype=np.uint8):
        writer.write(frame)
    writer.release()
    return path


def test_video_and_camera_into_an_out_with_results_are_refused(checkpoint, tmp_path, capsys):
    video = write_video(tmp_path / "clip.mp4")
    (image,) = write_images(tmp_path / "in", "a")
    out = tmp_path / "P"
    predict = ["predict", "--checkpoint", checkpoint, "--out", out]
    assert run(capsys, *predict, "--video", video)[0] == 0
    for source in (["--video", video], ["--camera", "0"], [image]):
        err = refused(capsys, *predict, *source)
        assert "pass --overwrite" in err and "frames.jsonl" in err and "video.mp4" in err
    assert run(capsys, *predict, image, "--overwrite")[0] == 0  # the video's files go
    assert sorted(p.name for p in out.iterdir()) == [
        ".sgdn-predict.json", "a.json", "a_overlay.png", "predictions.json"
    ]  # fmt: skip
    assert "a.json" in refused(capsys, *predict, "--camera", "0")  # an image run's results too
    assert run(capsys, *predict, "--video", video, "--overwrite")[0] == 0
    assert sorted(p.name for p in out.iterdir()) == [".sgdn-predict.json", "frames.jsonl",
                                                    "video.mp4"]  # fmt: skip


def test_an_image_named_predictions_is_refused(checkpoint, tmp_path, capsys):
    images = write_images(tmp_path / "in", "a", "predictions")
    err = refused(capsys, "predict", "--checkpoint", checkpoint, *images, "--out", tmp_path / "P")
    assert "predictions.png" in err and "rename the image" in err


def test_predict_into_its_image_folder_never_detects_on_its_overlays(checkpoint, tmp_path, capsys):
    folder = tmp_path / "imgs"
    write_images(folder, "a", "b")
    user_file = folder / "b.json"
    user_file.write_text('{"mine": true}')
    predict = ["predict", "--checkpoint", checkpoint, folder, "--out", folder]
    assert "b.json" in refused(capsys, *predict)  # would replace the user's b.json
    user_file.unlink()
    assert run(capsys, *predict)[0] == 0
    assert "pass --overwrite" in refused(capsys, *predict)
    code, out, _ = run(capsys, *predict, "--overwrite")
    assert code == 0 and "left out 2 image(s)" in out and "overlay.png:" not in out
    ids = [i["id"] for i in json.loads((folder / "predictions.json").read_text())["images"]]
    assert sorted(ids) == ["a", "b"]


def test_an_unwritable_predict_out_is_named_before_the_model_loads(tmp_path, capsys):
    (image,) = write_images(tmp_path, "a")
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    missing_model = tmp_path / "no.pt"  # never read: the output is checked first
    err = refused(capsys, "predict", "--checkpoint", missing_model, image, "--out", blocker / "P")
    assert "is a file, not a folder" in err


# --- outputs checked before the work --------------------------------------------------------


def test_outputs_under_a_file_are_refused_before_the_work(checkpoint, tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    inside = blocker / "x.json"
    assert "is a file" in refused(capsys, "bench-data", "--num", "2", "--size", "64",
                                  "--repeat", "1", "--json", inside)  # fmt: skip
    assert "is a file" in refused(capsys, "model-summary", "--config", CPU_SMALL, "--json", inside)
    assert "is a file" in refused(capsys, "sim", "--policy", "random", "--num", "1",
                                  "--json", inside)  # fmt: skip
    assert "is a file" in refused(capsys, "sim", "--policy", "random", "--num", "1",
                                  "--video", blocker)  # fmt: skip
    err = refused(capsys, "eval", "--checkpoint", checkpoint, "--data", "synth:2:0:64",
                  "--failures", blocker, "--json", tmp_path / "e.json")  # fmt: skip
    assert "is a file; give a folder" in err and not (tmp_path / "e.json").exists()


def test_a_resumed_run_whose_checkpoints_cannot_be_written_trains_nothing(
    tmp_path, capsys, monkeypatch
):
    import tempfile

    from sgdn.config import dump_config, load_config

    run_dir = tmp_path / "run"
    (run_dir / "checkpoints").mkdir(parents=True)
    (run_dir / "config.yaml").write_text(dump_config(load_config(CPU_SMALL)))
    (run_dir / "checkpoints" / "last.pt").write_bytes(b"never read")
    real = tempfile.mkstemp

    def read_only(*args, dir=None, **kwargs):  # root writes anywhere: fake a read-only mount
        if dir is not None and Path(dir).name == "checkpoints":
            raise OSError(30, "Read-only file system")
        return real(*args, dir=dir, **kwargs)

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    err = refused(capsys, "train", "--resume", run_dir, "--no-progress")
    assert "cannot write" in err and "Read-only file system" in err


# --- relabel --------------------------------------------------------------------------------


def test_relabel_labels_cornell_photos_that_have_depth(cornell_samples, tmp_path, capsys):
    for source in ("both", "masks"):
        out = tmp_path / source
        code, _, err = run(capsys, "relabel", "--data", f"cornell:{cornell_samples}",
                           "--out", out, "--source", source, "--limit", "1")  # fmt: skip
        assert code == 0, err
        assert (out / "pcd0100Label.txt").stat().st_size > 0  # was a 0-byte label


def test_relabel_names_images_left_without_a_label(tmp_path, capsys, monkeypatch):
    from sgdn.data import relabel
    from sgdn.data.sample import GraspLabel

    def empty(sample, source, gripper):
        return relabel.replace(sample, label=GraspLabel.empty(*sample.image.shape[:2]))

    monkeypatch.setattr(relabel, "relabel_sample", empty)
    out = tmp_path / "R"
    code, _, err = run(capsys, "relabel", "--data", "synth:2:0:64", "--out", out)
    assert code == 1 and "2 of 2 image(s) got no grasp pixel" in err
    assert len(json.loads((out / "synth.json").read_text())["empty_labels"]) == 2


def test_relabel_without_depth_for_masks_leaves_no_folder(tmp_path, capsys):
    data = tmp_path / "data"
    assert run(capsys, "synth", "--out", data, "--num", "1", "--size", "64",
               "--format", "cornell")[0] == 0  # fmt: skip
    for depth in data.rglob("*d.tiff"):
        depth.unlink()
    code, _, err = run(capsys, "relabel", "--data", f"cornell:{data}", "--out", tmp_path / "R",
                       "--source", "masks")  # fmt: skip
    assert code == 2 and "no sample could be written" in err and "needs a mask or depth" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data"]  # no R, no .R.partial-*


def test_the_hidden_folder_of_a_killed_write_is_removed_by_the_next(tmp_path, capsys):
    from sgdn.data.synth import SynthConfig, SynthDataset
    from sgdn.data.writers import write_dataset

    stale = tmp_path / ".out.partial-999999999-abc"
    (stale / "01").mkdir(parents=True)
    (stale / "01" / "big.png").write_bytes(b"x" * 1000)
    write_dataset(SynthDataset(1, 0, SynthConfig(image_size=64)), tmp_path / "out")
    assert f"note: removed {stale}, left by an interrupted write" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]
