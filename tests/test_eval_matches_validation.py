"""``sgdn eval`` scores a checkpoint exactly as its training validation did.

Both decode through ``GraspDecoder.from_config`` of the checkpoint's config, whose triangle
base ``d`` (original-image pixels) is resolved once when training starts. The scenes here are
at a non-default size and scale, where a base kept in network-input pixels and scaled back
gives a different (wrong) jaw, so a second convention anywhere would change the score.
Validation scores the width head's openings as they are (``sgdn eval --opening network``);
``sgdn eval``'s default also widens them where the depth shows the object
(:mod:`sgdn.detect.opening`).
"""

from __future__ import annotations

import csv
import json

import pytest

from sgdn.checkpoint import load_checkpoint
from sgdn.cli import main

SMALL = [
    "--config", "configs/cpu_small.yaml", "--no-progress",
    "train.epochs=1", "train.batch_size=4", "train.max_steps_per_epoch=2",
    "detect.confidence_threshold=0.0",  # every image gets a grasp, so the base decides
]  # fmt: skip


def _train_then_eval(tmp_path, data: str, *overrides: str) -> tuple[float, dict, dict, dict]:
    run = tmp_path / "run"
    assert main(["train", "--data", data, "--out", str(run), *SMALL, *overrides]) == 0
    with open(run / "metrics.csv") as handle:
        validation = float(list(csv.DictReader(handle))[-1]["val_accuracy"])
    checkpoint = run / "checkpoints" / "last.pt"
    out, predictions = tmp_path / "eval.json", tmp_path / "pred.json"
    args = ["eval", "--checkpoint", str(checkpoint), "--data", data, "--split", "image-wise"]
    args += ["--json", str(out), "--predictions-out", str(predictions), "--batch-size", "4"]
    args += ["--dtype", "fp32"]  # validation runs the network in fp32
    args += ["--opening", "network"]  # and scores the width head's openings, not widened
    assert main(args) == 0
    config = load_checkpoint(checkpoint)["config"]
    return validation, json.loads(out.read_text()), json.loads(predictions.read_text()), config


def _bases(predictions: dict) -> set[float]:
    return {g.get("base", 40.0) for image in predictions["images"] for g in image["grasps"]}


def test_eval_equals_validation_on_synthetic_scenes_at_another_size(tmp_path):
    # 160 px scenes into the 64 px network: d = 40 * 160 / 320 = 20 px, the labeller's
    validation, result, predictions, config = _train_then_eval(
        tmp_path, "synth:24:3:160", "data.augment.scale=0.4"
    )
    assert config["data"]["gripper_base_px"] == pytest.approx(20.0)
    assert result["num_images"] == 6
    assert result["accuracy"] == pytest.approx(validation, abs=1e-4)  # the CSV keeps 6 digits
    assert _bases(predictions) == {20.0}


def test_eval_equals_validation_on_jacquard_samples(tmp_path, jacquard_samples):
    # 1024 px scenes into the 64 px network; Jacquard gives no base: the paper's 40 px
    validation, result, predictions, config = _train_then_eval(
        tmp_path, f"jacquard:{jacquard_samples}", "data.augment.scale=0.0625"
    )
    assert config["data"]["gripper_base_px"] == pytest.approx(40.0)
    assert result["num_images"] == 6
    assert result["accuracy"] == pytest.approx(validation, abs=1e-4)
    assert _bases(predictions) == {40.0}
