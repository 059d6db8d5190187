"""sgdn.sim trials end to end: the oracle succeeds, runs are deterministic (also across worker
processes), the detector path runs, reports count correctly, the command writes its files."""

from __future__ import annotations

import json
import math

import pytest

from sgdn.cli import main
from sgdn.data.sample import GraspLabel
from sgdn.sim.oracle import layout_is_one_way, oracle_grasps, reversible_pixels
from sgdn.sim.report import wilson_interval
from sgdn.sim.runner import demo_metrics, prepare_scene, run_trials
from sgdn.sim.settings import SimSettings
from sgdn.sim.trial import FLY_OFF_SPEED, REASONS

SINGLE = SimSettings().with_overrides(scene={"kind": "single"})
ALL = SimSettings()


def without_timing(summary: dict) -> dict:
    return {k: v for k, v in summary.items() if k not in ("wall_seconds", "workers")}


def test_oracle_lifts_a_single_object():
    summary = run_trials("oracle", 1, seed=0, settings=SINGLE)
    trial = summary["per_trial"][0]
    assert trial["outcome"] == "success", trial["detail"]
    assert trial["rise_m"] >= SINGLE.trial.success_lift_m
    assert summary["success_rate"] == 1.0 and summary["max_object_speed"] < 2.0
    assert trial["pose"]["frame"] == "world" and trial["grasp"]["width"] > 0


def test_trials_are_deterministic_for_a_seed_in_and_across_processes():
    first = run_trials("random", 3, seed=5, settings=ALL)
    again = run_trials("random", 3, seed=5, settings=ALL, workers=2)
    assert without_timing(first) == without_timing(again)
    assert first["max_object_speed"] < FLY_OFF_SPEED  # nothing thrown by the solver
    other = run_trials("random", 3, seed=6, settings=ALL)
    assert [t["seed"] for t in other["per_trial"]] != [t["seed"] for t in first["per_trial"]]


def test_model_policies_run_the_detector_path(tmp_path):
    from conftest import write_tiny_checkpoint

    checkpoint = write_tiny_checkpoint(tmp_path / "tiny.pt", num_angle_bins=12, seed=0)
    runs = (
        ("model", None, None, None), ("symmetric", "network", 1, 0.5),
        ("symmetric-checked", None, 3, None),
    )  # fmt: skip
    for policy, opening, candidates, floor in runs:
        summary = run_trials(
            policy, 2, seed=1, settings=SINGLE, checkpoint=checkpoint, opening=opening,
            candidates=candidates, direction_floor=floor,
        )  # fmt: skip
        assert summary["policy"] == policy and summary["num_trials"] == 2
        assert summary["opening"] == (opening or "fingers")  # the detector's default
        assert summary["candidates"] == (candidates or 10)  # the model policies' default
        assert summary["direction_floor"] == (floor or 0.05)  # the detector's default
        for trial in summary["per_trial"]:
            assert trial["outcome"] == "success" or trial["reason"] in REASONS
            assert (trial["grasp"] is None) == (trial["reason"] == "no grasp detected")
    from sgdn.detect.detector import GraspDetector

    detector = GraspDetector.from_checkpoint(checkpoint)
    metrics = demo_metrics(detector, num=1, seed=2)
    assert detector.candidates == 1  # the demo's detector itself is left as it was
    assert set(metrics) >= {"sim_success_rate", "sim_ci95", "sim_num_trials", "sim_seconds"}
    assert metrics["sim_num_trials"] == 1 and 0.0 <= metrics["sim_success_rate"] <= 1.0


def test_symmetric_checked_turns_the_grasp_whose_single_finger_lands_on_a_wall():
    """``symmetric-checked`` reads the network modulo pi: of a peak and its turn by pi it takes
    the one whose fingertips are clear in depth, in random order when both are."""
    import numpy as np

    from sgdn.detect.results import Detection
    from sgdn.geometry import TriangleGrasp
    from sgdn.sim.observe import Observation
    from sgdn.sim.policies import ModelPolicy

    peak = TriangleGrasp(64.0, 48.0, 0.0, 30.0, 20.0)  # single finger at x 79, base at x 49

    class Peaks:  # a detector whose only peak is ``peak``
        opening, candidates = "network", 1

        def with_settings(self, **overrides):
            return self

        def detect(self, rgb, depth=None, top_k=1):
            return Detection([peak], [(peak.theta,)], rgb.shape[:2], np.eye(2, 3))

    def picked(depth, seed):
        camera = np.array([[1, 0, 0, 0], [0, -1, 0, 0], [0, 0, -1, 1], [0, 0, 0, 1]], float)
        rgb = np.zeros((96, 128, 3), np.uint8)
        seen = Observation(rgb, depth, (100.0, 100.0, 64.0, 48.0), camera)
        policy = ModelPolicy(detector=Peaks(), turn="checked")
        return policy.propose(seen, np.random.default_rng(seed)).grasp.theta

    depth = np.full((96, 128), 1.0, np.float32)
    depth[40:57, 56:73] = 0.95  # the object
    assert {round(picked(depth, seed), 3) for seed in range(8)} == {0.0, round(math.pi, 3)}
    depth[42:55, 75:85] = 0.9  # a wall where the single finger lands
    assert all(picked(depth, seed) == pytest.approx(math.pi) for seed in range(8))


def test_one_way_scenes_hold_only_one_directional_labels():
    settings = SimSettings().with_overrides(scene={"kind": "one-way"})
    world, observation, seed, attempts = prepare_scene(1234, settings)
    world.close()
    assert layout_is_one_way(seed, settings) and attempts >= 1
    assert observation.mask is not None and observation.mask.max() >= 1
    # in the rendered scene too, the oracle finds grasps and none of them can be turned by pi
    assert oracle_grasps(observation.mask, observation.depth, settings).one_way
    label = GraspLabel.empty(2, 3)
    label.confidence[:] = 1
    label.angles[0] = 0.5
    label.angles[1, 0, 0] = 0.5 + math.pi  # (0, 0): both ways; (0, 1): any angle
    label.any_angle[0, 1] = True
    assert reversible_pixels(label).tolist() == [[True, True, False], [False, False, False]]


def test_wilson_interval_and_bad_requests():
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-4)
    assert wilson_interval(10, 10)[1] == 1.0
    with pytest.raises(ValueError, match="unknown policy 'nope'; known: model"):
        run_trials("nope", 1)
    with pytest.raises(ValueError, match="--checkpoint"):
        run_trials("flipped", 1)
    with pytest.raises(ValueError, match="num >= 1"):
        run_trials("oracle", 0)
    with pytest.raises(ValueError, match="opening= is for a checkpoint"):
        run_trials("model", 1, checkpoint=__file__, opening="wide")
    with pytest.raises(ValueError, match="need candidates >= 1"):
        run_trials("model", 1, checkpoint=__file__, candidates=0)
    with pytest.raises(ValueError, match="direction_floor must be"):
        run_trials("model", 1, checkpoint=__file__, direction_floor=1.5)


def test_sim_command_writes_report_video_and_contact_sheet(tmp_path, capsys):
    out, video = tmp_path / "sim.json", tmp_path / "video"
    args = ["sim", "--policy", "oracle", "--num", "1", "--scenes", "single"]
    assert main([*args, "--json", str(out), "--video", str(video)]) == 0
    printed = capsys.readouterr().out
    assert "success rate" in printed and "95 % interval" in printed and "by object kind" in printed
    report = json.loads(out.read_text())
    assert {"success_rate", "num_trials", "per_trial", "settings"} <= set(report)
    assert set(report["per_trial"][0]) >= {
        "seed",
        "object_kind",
        "grasp",
        "pose",
        "outcome",
        "reason",
    }
    assert report["settings"]["gripper"]["base_m"] == 0.05
    assert (video / "contact_sheet.png").is_file()
    assert [p.suffix for p in video.glob("trial_*")] in ([".mp4"], [".gif"])
