"""DetectConfig: the one home of inference settings, in checkpoints, old configs and flags."""

from __future__ import annotations

import dataclasses

import pytest
import torch

from sgdn.config import (
    DETECT_FIELDS,
    DetectConfig,
    ExperimentConfig,
    ModelConfig,
    config_from_dict,
    config_to_dict,
    load_config,
)

TINY = ModelConfig(backbone="resnet18", num_angle_bins=12, input_size=32)
CHOSEN = {
    "confidence_threshold": 0.05, "sigma": 3.0, "min_distance": 4, "min_opening_px": 20.0,
    "point_score": "grasp-x-direction", "crop": "object", "opening": "network", "candidates": 4,
    "clearance_px": 2.0, "direction_floor": 0.1, "tta": "hflip", "dtype": "fp32",
}  # fmt: skip


def test_defaults_are_the_decoding_of_before():
    from sgdn.decoding import GraspDecoder
    from sgdn.detect.detector import DIRECTION_FLOOR
    from sgdn.detect.opening import DEFAULT_OPENING

    detect = DetectConfig()
    assert (detect.confidence_threshold, detect.sigma, detect.min_opening_px) == (0.5, 0.0, 0.0)
    assert (detect.point_score, detect.crop, detect.candidates) == ("grasp", "center", 1)
    assert detect.min_distance == GraspDecoder().min_distance
    assert (detect.opening, detect.direction_floor) == (DEFAULT_OPENING, DIRECTION_FLOOR)
    assert (detect.clearance_px, detect.tta, detect.dtype) == (0.0, "none", "auto")
    assert tuple(CHOSEN) == DETECT_FIELDS


def test_detect_config_round_trips_through_a_checkpoint(tmp_path):
    from sgdn.checkpoint import load_model, save_checkpoint
    from sgdn.detect.detector import GraspDetector
    from sgdn.model import build_model

    torch.manual_seed(0)
    cfg = ExperimentConfig(model=TINY, detect=DetectConfig(**CHOSEN))
    path = save_checkpoint(tmp_path / "c.pt", build_model(TINY), None, None, 0, cfg)
    _, loaded = load_model(path)
    assert loaded.detect == cfg.detect
    detector = GraspDetector.from_checkpoint(path)
    assert detector.settings == cfg.detect and detector.describe() == CHOSEN
    assert (detector.decoder.sigma, detector.decoder.min_distance, detector.crop) == (
        3.0,
        4,
        "object",
    )
    assert (detector.tta, detector.dtype, detector.opening) == ("hflip", "fp32", "network")
    assert GraspDetector.from_checkpoint(path, sigma=1.0, tta="none").decoder.sigma == 1.0


def test_an_old_config_dict_upgrades_to_the_same_detect_config():
    old = config_to_dict(ExperimentConfig())
    del old["detect"]
    old["train"].update(
        confidence_threshold=0.05, confidence_sigma=3.0, min_opening_px=20,
        point_score="grasp-x-direction",
    )  # fmt: skip
    old["data"]["eval_crop"] = "object"
    expected = DetectConfig(
        confidence_threshold=0.05, sigma=3.0, min_opening_px=20.0,
        point_score="grasp-x-direction", crop="object",
    )  # fmt: skip
    assert config_from_dict(old).detect == expected
    assert config_from_dict(old, strict=True).detect == expected  # moved keys are not refused
    overrides = ["train.confidence_sigma=3.0", "data.eval_crop=object"]
    assert load_config(None, overrides).detect == DetectConfig(sigma=3.0, crop="object")


def test_a_checkpoint_of_an_earlier_release_detects_with_its_old_keys(tmp_path):
    from sgdn.checkpoint import load_checkpoint, save_checkpoint
    from sgdn.detect.detector import GraspDetector
    from sgdn.model import build_model

    path = save_checkpoint(
        tmp_path / "c.pt", build_model(TINY), None, None, 0, ExperimentConfig(model=TINY)
    )
    state = load_checkpoint(path)
    del state["config"]["detect"]  # as written before the detect section
    state["config"]["train"].update(confidence_sigma=2.0, point_score="grasp-x-direction")
    state["config"]["data"]["eval_crop"] = "object"
    torch.save(state, tmp_path / "old.pt")
    detector = GraspDetector.from_checkpoint(tmp_path / "old.pt")
    assert (detector.decoder.sigma, detector.decoder.point_score) == (2.0, "grasp-x-direction")
    assert detector.crop == "object"


def test_the_shipped_model_reads_as_its_detect_section():
    from sgdn.checkpoint import checkpoint_config, load_checkpoint
    from sgdn.pretrained import model_path

    detect = checkpoint_config(load_checkpoint(model_path("tabletop-small"))).detect
    assert (detect.confidence_threshold, detect.sigma, detect.min_opening_px) == (0.05, 3.0, 20)
    assert (detect.point_score, detect.crop) == ("grasp-x-direction", "object")


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("confidence_threshold", 1.0, r"detect.confidence_threshold must be in \[0, 1\)"),
     ("sigma", -1.0, "detect.sigma must be >= 0 pixels"),
     ("min_distance", -1, "detect.min_distance must be an integer >= 0"),
     ("candidates", 0, "detect.candidates must be an integer >= 1"),
     ("direction_floor", 1.0, r"detect.direction_floor must be in \[0, 1\)"),
     ("crop", "middle", "detect.crop must be one of"),
     ("tta", "flip", "detect.tta must be one of"),
     ("dtype", "fp8", "detect.dtype must be one of")],
)  # fmt: skip
def test_out_of_range_settings_are_refused(field, value, message):
    with pytest.raises(ValueError, match=message):
        DetectConfig(**{field: value})
    with pytest.raises(ValueError, match=message):
        load_config(None, [f"detect.{field}={value}"])


def test_an_unknown_override_is_refused_with_the_valid_names():
    from sgdn.detect.detector import GraspDetector

    cfg = ExperimentConfig(model=TINY)
    with pytest.raises(ValueError, match="unknown detector option") as error:
        GraspDetector.from_config(cfg, threshold=0.1)
    assert "'threshold'" in str(error.value)
    for name in (*DETECT_FIELDS, "gripper", "compile", "channels_last"):
        assert f"'{name}'" in str(error.value)
    detector = GraspDetector.from_config(cfg, confidence_threshold=0.1, channels_last=False)
    assert detector.confidence_threshold == 0.1 and not detector.channels_last


def test_with_settings_shares_the_network():
    from sgdn.detect.detector import GraspDetector

    detector = GraspDetector.from_config(ExperimentConfig(model=TINY))
    checked = detector.with_settings(candidates=10, clearance_px=3.0)
    assert (checked.candidates, checked.clearance_px) == (10, 3.0)
    assert detector.candidates == 1 and checked.model is detector.model
    with pytest.raises(ValueError, match="fixed when the network is built"):
        detector.with_settings(tta="d4")
    with pytest.raises(ValueError, match="valid names"):
        detector.with_settings(threshold=0.2)


def _options(command: str) -> set[str]:
    from sgdn.cli import build_parser

    parser = build_parser()._subparsers._group_actions[0].choices[command]
    return {flag for action in parser._actions for flag in action.option_strings}


def test_every_detecting_command_has_the_same_detection_flags():
    flags = {"--" + name.replace("_", "-") for name in DETECT_FIELDS}
    for command in ("eval", "predict", "serve", "bench"):
        options = _options(command)
        assert flags <= options, (command, sorted(flags - options))
        assert {"--threshold", "--min-opening"} <= options  # the spellings of before
    assert {"--opening", "--candidates", "--direction-floor"} <= _options("sim")


def test_the_flags_become_overrides_and_the_aliases_agree():
    from sgdn.cli import build_parser
    from sgdn.commands._options import detect_overrides

    base = ["predict", "--checkpoint", "c.pt", "--out", "o", "x.png"]
    assert detect_overrides(build_parser().parse_args(base)) == {}  # the model's own
    old = build_parser().parse_args([*base, "--threshold", "0.2", "--min-opening", "9"])
    new = build_parser().parse_args(
        [*base, "--confidence-threshold", "0.2", "--min-opening-px", "9"]
    )
    assert detect_overrides(old) == detect_overrides(new) == {
        "confidence_threshold": 0.2, "min_opening_px": 9.0,
    }  # fmt: skip
    given = build_parser().parse_args([*base, "--sigma", "2", "--crop", "object", "--tta", "d4"])
    assert detect_overrides(given) == {"sigma": 2.0, "crop": "object", "tta": "d4"}
    assert dataclasses.replace(DetectConfig(), **detect_overrides(given)).tta == "d4"
