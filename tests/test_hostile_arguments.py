"""Hostile arguments, configs and files on the command line: a one-line error naming the file,
flag or limit (exit 2), exit 1 for work that failed part way (a full disk), 130 after Ctrl-C;
never a traceback, never a silent default."""

from __future__ import annotations

import errno
import io
import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

from conftest import write_tiny_checkpoint
from sgdn.cli import main

CPU_SMALL = Path(__file__).resolve().parents[1] / "configs" / "cpu_small.yaml"
SIZE = 64
TINY_TRAIN = [
    "--config", str(CPU_SMALL), "--no-progress", "model.backbone=resnet18", "model.num_angle_bins=12",
    f"model.input_size={SIZE}", f"data.augment.crop_size={SIZE}", "model.aspp_channels=8",
    "model.low_level_channels=8", "model.head_channels=8", "train.batch_size=2",
    "train.max_steps_per_epoch=1", "train.num_workers=0", "train.device=cpu",
]  # fmt: skip


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return write_tiny_checkpoint(tmp_path_factory.mktemp("ckpt") / "tiny.pt", 12, seed=0)


def error_of(capsys, *args, code: int = 2) -> str:
    """The stderr of ``sgdn ARGS``, checked to be one line and the exit code ``code``."""
    result = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert result == code, err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    return err


def alias_bomb(levels: int = 7) -> str:
    """A few lines of YAML whose aliases expand to 9**levels values."""
    rows = ["&a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    rows += [f"&a{k} [{', '.join([f'*a{k - 1}'] * 9)}]" for k in range(1, levels)]
    return f"model:\n  aspp_rates: [{', '.join(rows)}]\n"


def test_a_yaml_alias_bomb_is_refused_at_once(tmp_path, capsys):
    path = tmp_path / "bomb.yaml"
    path.write_text(alias_bomb())
    err = error_of(capsys, "model-summary", "--config", path)
    assert "aliases" in err and "100,000" in err and str(path) in err
    from sgdn.config import load_config

    started = time.perf_counter()
    with pytest.raises(ValueError, match="expand to over"):
        load_config(path)
    assert time.perf_counter() - started < 2  # counted on the node graph, never expanded


def test_a_config_over_the_size_limit_is_refused(tmp_path, capsys):
    path = tmp_path / "big.yaml"
    path.write_text("name: x\n" + "#" * 1_000_001 + "\n")
    assert "over the limit of 1,000,000 bytes" in error_of(
        capsys, "model-summary", "--config", path
    )


@pytest.mark.parametrize("text", ["", "   \n", "# only a comment\n"])
def test_an_empty_config_file_is_refused_not_the_paper_model(tmp_path, capsys, text):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    assert f"{path} is empty" in error_of(capsys, "model-summary", "--config", path)


@pytest.mark.parametrize("lr", ["1e38", "11", "0", "-1e-4", "nan"])
def test_the_learning_rate_is_bounded(capsys, lr):
    err = error_of(capsys, "model-summary", "--config", CPU_SMALL, f"train.lr={lr}")
    assert "train.lr must be > 0 and <= 10" in err


@pytest.mark.parametrize("gamma", ["1.5", "1e38", "0", "-0.5", ".inf", "nan"])
def test_the_learning_rate_decay_is_bounded(capsys, gamma):
    err = error_of(capsys, "model-summary", "--config", CPU_SMALL, f"train.lr_gamma={gamma}")
    assert "train.lr_gamma must be > 0 and <= 1" in err


def test_a_predictions_json_nested_100000_deep(tmp_path, capsys):
    from sgdn.io import MAX_JSON_DEPTH

    path = tmp_path / "deep.json"
    path.write_text('{"images": ' + "[" * 100_000 + "]" * 100_000 + "}")
    main(["synth", "--out", str(tmp_path / "data"), "--num", "2", "--size", "64"])
    capsys.readouterr()
    err = error_of(
        capsys, "eval-predictions", "--predictions", path, "--data", f"sgdn:{tmp_path / 'data'}"
    )
    assert str(path) in err and f"deeper than {MAX_JSON_DEPTH}" in err


@pytest.mark.parametrize("name", ["banana", "cuda:x", "gpu", "", "cpu:0:1"])
def test_device_names_are_checked(name):
    from sgdn.runtime import check_device_name, resolve_device

    with pytest.raises(ValueError, match="device must be one of auto, cpu, cuda, cuda:N, mps"):
        resolve_device(name)
    with pytest.raises(ValueError, match="device must be one of"):
        check_device_name(name)


def test_every_command_with_device_refuses_banana(tmp_path, capsys, checkpoint):
    data = tmp_path / "data"
    main(["synth", "--out", str(data), "--num", "2", "--size", "64"])
    capsys.readouterr()
    images = tmp_path / "images"
    images.mkdir()
    for args in (
        ["eval", "--checkpoint", checkpoint, "--data", f"sgdn:{data}"],
        ["predict", "--checkpoint", checkpoint, data, "--out", tmp_path / "p"],
        ["bench", "--checkpoint", checkpoint, "--batch-sizes", "1", "--iterations", "1"],
        ["serve", "--checkpoint", checkpoint],
        ["label", "--images", images, "--out", tmp_path / "o", "--assist", checkpoint,
         "--no-browser"],
        ["train", *TINY_TRAIN, "--data", f"sgdn:{data}", "--out", tmp_path / "r"],
    ):  # fmt: skip
        device = ["train.device=banana"] if args[0] == "train" else ["--device", "banana"]
        assert "got 'banana'" in error_of(capsys, *args, *device), args


@pytest.mark.parametrize("content", [b"not onnx", b"", b"\x08\x07" + bytes(range(256))])
def test_a_non_onnx_file_is_one_line_in_eval_and_serve(tmp_path, capsys, content):
    pytest.importorskip("onnxruntime")
    path = tmp_path / "m.onnx"
    path.write_bytes(content)
    for args in (["eval", "--data", "synth:2:0:64"], ["serve", "--port", "0"]):
        err = error_of(capsys, *args, "--checkpoint", path, "--device", "cpu")
        assert str(path) in err and "not an ONNX model" in err, err


class FullDisk(io.RawIOBase):
    """A file that takes ``room`` bytes, then fails as a full disk does."""

    def __init__(self, handle, room: int = 4096) -> None:
        self.handle, self.room = handle, room

    def writable(self) -> bool:
        return True

    def write(self, data) -> int:
        if self.room < len(data):
            raise OSError(errno.ENOSPC, "No space left on device")
        self.room -= len(data)
        return self.handle.write(data)


def test_a_full_disk_while_training_keeps_the_last_checkpoint(tmp_path, capsys, monkeypatch):
    real_save = torch.save

    def save(obj, handle, *args, **kwargs):
        if isinstance(obj, dict) and obj.get("epoch", 0) >= 2:
            return real_save(obj, FullDisk(handle), *args, **kwargs)
        return real_save(obj, handle, *args, **kwargs)

    monkeypatch.setattr(torch, "save", save)
    out = tmp_path / "run"
    args = [*TINY_TRAIN, "train.epochs=3", "--data", f"synth:4:0:{SIZE}", "--out", out]
    err = error_of(capsys, "train", *args, code=1)
    assert "No space left on device" in err and "--resume" in err, err
    kept = torch.load(out / "checkpoints" / "last.pt", weights_only=True)
    assert kept["epoch"] == 1
    assert not list((out / "checkpoints").glob(".*.tmp"))


def test_a_full_disk_is_an_os_error_naming_the_file_and_the_old_file_stays(tmp_path):
    from sgdn.io import atomic_torch_save, atomic_write

    path = tmp_path / "last.pt"
    atomic_torch_save(path, {"epoch": 1})
    with pytest.raises(OSError) as raised:
        atomic_write(path, lambda handle: torch.save({"x": torch.zeros(10_000)}, FullDisk(handle)))
    assert raised.value.errno == errno.ENOSPC and str(path) in str(raised.value)
    assert torch.load(path, weights_only=True) == {"epoch": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["last.pt"]


def test_serve_refuses_zero_threads_before_loading(capsys, checkpoint):
    for flag in ("--threads", "--lanes"):
        assert "must be >= 1" in error_of(capsys, "serve", "--checkpoint", checkpoint, flag, "0")


def test_serve_checks_host_and_port_before_loading(capsys, checkpoint, monkeypatch):
    import sgdn.serve.server as server

    def never(settings):
        raise AssertionError("the model loaded before the address was checked")

    monkeypatch.setattr(server, "build_app", never)
    err = error_of(capsys, "serve", "--checkpoint", checkpoint, "--host", "999.1.1.1")
    assert "--host 999.1.1.1" in err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        err = error_of(capsys, "serve", "--checkpoint", checkpoint, "--port", port)
    assert f"cannot listen on 127.0.0.1:{port}" in err and "--port" in err


def test_label_checks_its_port_before_opening_the_images(tmp_path, capsys, monkeypatch):
    import sgdn.serve.server as server

    monkeypatch.setattr(server, "build_label_app", lambda *a: pytest.fail("opened first"))
    (tmp_path / "images").mkdir()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        err = error_of(capsys, "label", "--images", tmp_path / "images", "--out",
                       tmp_path / "out", "--port", port, "--no-browser")  # fmt: skip
    assert f"cannot listen on 127.0.0.1:{port}" in err


def assert_ctrl_c_exits_130_and_sigterm_0(*arguments: str) -> None:
    """Start ``sgdn ARGUMENTS`` (a command that serves: ``--port`` is added), wait until it
    answers, stop it with each signal and check the exit code."""
    from sgdn.serve import process as serve_process

    for sent, expected in ((signal.SIGINT, 130), (signal.SIGTERM, 0)):
        process, url = serve_process.launch(*arguments, quiet=True)
        serve_process.wait_until_up(process, url)
        process.send_signal(sent)
        assert process.wait(timeout=60) == expected, (arguments[0], sent)


def test_serve_exits_130_on_ctrl_c_and_0_on_sigterm(checkpoint):
    assert_ctrl_c_exits_130_and_sigterm_0(
        "serve", "--checkpoint", str(checkpoint), "--threads", "1"
    )


def test_label_exits_130_on_ctrl_c_and_0_on_sigterm(tmp_path):
    import cv2
    import numpy as np

    (tmp_path / "images").mkdir()
    cv2.imwrite(str(tmp_path / "images" / "a.png"), np.full((48, 64, 3), 128, np.uint8))
    assert_ctrl_c_exits_130_and_sigterm_0(
        "label", "--images", str(tmp_path / "images"), "--out", str(tmp_path / "out"),
        "--no-browser",
    )  # fmt: skip
    assert (tmp_path / "out").is_dir()


def test_bench_and_model_summary_sizes_are_bounded(capsys, checkpoint):
    err = error_of(capsys, "bench", "--checkpoint", checkpoint, "--image-size", "100000x100000")
    assert "over the limit of 50,000,000" in err
    err = error_of(capsys, "bench", "--checkpoint", checkpoint, "--batch-sizes", "1,1000")
    assert "at batch 1000" in err
    err = error_of(capsys, "model-summary", "--config", CPU_SMALL, "--input-size", "100000")
    assert "over the limit of 2048" in err


def test_demo_refuses_negative_sim_trials(tmp_path, capsys):
    err = error_of(capsys, "demo", "--sim-trials", "-3", "--out", tmp_path / "d")
    assert "--sim-trials" in err and not (tmp_path / "d").exists()


def test_the_object_wise_refusal_names_options_that_exist():
    from sgdn.data.splits import object_wise_split

    with pytest.raises(ValueError) as refused:
        object_wise_split(["a", "b", "c", "d"], [None] * 4)
    message = str(refused.value)
    assert "--contiguous" not in message
    assert "data.object_ids=FILE" in message and "data.split=image-wise" in message


def test_bench_data_finds_its_default_config_outside_the_repository(tmp_path):
    data = tmp_path / "data"
    assert main(["synth", "--out", str(data), "--num", "2", "--size", "64"]) == 0
    out = tmp_path / "bench.json"
    command = [sys.executable, "-m", "sgdn", "bench-data", "--data", f"sgdn:{data}",
               "--repeat", "1", "--json", str(out)]  # fmt: skip
    done = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert json.loads(out.read_text())
