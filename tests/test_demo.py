"""A heavily shortened `sgdn demo`: the output layout and keys, not the accuracy."""

from __future__ import annotations

import json

import pytest

from sgdn.checkpoint import load_model
from sgdn.cli import main
from sgdn.detect.detector import GraspDetector


def test_short_demo_writes_checkpoint_metrics_overlays_and_curves(tmp_path, capsys):
    out = tmp_path / "demo"
    code = main(
        ["demo", "--out", str(out), "--minutes", "0.1", "--train-scenes", "8",
         "--val-scenes", "2", "--test-scenes", "4", "--overlays", "2", "--sim-trials", "2",
         "train.batch_size=4"]
    )  # fmt: skip
    assert code == 0
    metrics = json.loads((out / "metrics.json").read_text())
    expected = {"accuracy", "num_images", "num_correct", "per_image", "settings",
                "num_missing_predictions", "num_unknown_predictions", "data",
                "num_dropped_predictions", "num_dropped_ground_truth",
                "accuracy_symmetric", "train_seconds", "images_per_s", "dtype",
                "sim_success_rate", "sim_num_trials"}  # fmt: skip
    assert expected <= set(metrics)
    assert metrics["num_images"] == 4 and metrics["settings"]["angle_mode"] == "directional"
    assert 0.0 <= metrics["accuracy"] <= metrics["accuracy_symmetric"] <= 1.0
    assert metrics["sim_num_trials"] == 2 and 0.0 <= metrics["sim_success_rate"] <= 1.0
    assert len(list((out / "overlays").glob("*.png"))) == 2
    assert (out / "curves.png").stat().st_size > 0
    model, cfg = load_model(out / "checkpoint.pt")
    assert cfg.model.input_size == 64
    assert cfg.data.gripper_base_px == pytest.approx(40 * 128 / 320)  # the scenes' gripper
    detector = GraspDetector.from_checkpoint(out / "checkpoint.pt")
    assert detector.scale == 0.5 and detector.base_px == pytest.approx(16.0)  # original pixels
    printed = capsys.readouterr().out
    assert "direction-aware" in printed and "images/s" in printed
    again = ["demo", "--out", str(out), "--minutes", "0.05", "--train-scenes", "4",
             "--val-scenes", "2", "--test-scenes", "2", "--overlays", "0", "--sim-trials", "0",
             "train.batch_size=4"]  # fmt: skip
    assert main(again) == 0  # a second demo into the same folder replaces the first's run
    assert json.loads((out / "metrics.json").read_text())["num_images"] == 2


def test_demo_config_ships_inside_the_package():
    """The demo's configuration is package data, so ``sgdn demo`` works outside a checkout."""
    from pathlib import Path

    import sgdn
    from sgdn.demo import default_config_path

    path = default_config_path()
    assert path is not None and path.is_file()
    assert Path(sgdn.__file__).resolve().parent in path.parents
