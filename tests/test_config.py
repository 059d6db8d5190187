"""Experiment configs: paper defaults, YAML files, overrides, round trips, clear errors."""

from __future__ import annotations

from pathlib import Path

import pytest

from sgdn.config import (
    ExperimentConfig,
    config_from_dict,
    config_to_dict,
    dump_config,
    load_config,
)

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_defaults_are_the_paper():
    cfg = ExperimentConfig()
    assert cfg.model.backbone == "resnet101"
    assert cfg.model.num_angle_bins == 120
    assert cfg.model.input_size == 320
    assert cfg.model.output_stride == 16
    assert cfg.model.aspp_rates == (6, 12, 18)
    assert cfg.train.batch_size == 12
    assert cfg.train.epochs == 1500
    assert cfg.train.lr_milestones == (200, 500, 800, 1000)
    assert cfg.train.lr_gamma == 0.5


def test_round_trip_through_dict_and_yaml(tmp_path):
    cfg = load_config(None, ["train.epochs=3", "model.aspp_rates=[1, 2, 3]", "data.spec=x:y"])
    assert cfg.train.epochs == 3 and cfg.model.aspp_rates == (1, 2, 3)
    assert config_from_dict(config_to_dict(cfg)) == cfg
    path = tmp_path / "run.yaml"
    path.write_text(dump_config(cfg))
    assert load_config(path) == cfg


def test_overrides_apply_on_top_of_the_file(tmp_path):
    path = tmp_path / "exp.yaml"
    path.write_text("model:\n  backbone: resnet18\ntrain:\n  lr: 0.01\n")
    cfg = load_config(path, ["train.lr=0.5", "loss.angle_weight=2"])
    assert cfg.model.backbone == "resnet18"
    assert cfg.train.lr == 0.5
    assert cfg.loss.angle_weight == 2.0 and isinstance(cfg.loss.angle_weight, float)
    assert cfg.train.epochs == 1500  # untouched default


def test_unknown_keys_and_bad_values_are_named(tmp_path):
    with pytest.raises(ValueError, match="valid keys"):
        load_config(None, ["train.epoch=3"])
    with pytest.raises(ValueError, match="train.batch_size must be int"):
        load_config(None, ["train.batch_size=big"])
    with pytest.raises(ValueError, match="section.field=value"):
        load_config(None, ["train.epochs"])
    with pytest.raises(ValueError, match="angle_pixels"):
        load_config(None, ["loss.angle_pixels=somewhere"])
    with pytest.raises(FileNotFoundError):
        load_config(tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("model: [1, 2\n")
    with pytest.raises(ValueError, match="bad.yaml"):
        load_config(bad)


@pytest.mark.parametrize("k", [36, 72, 120])
def test_paper_config_files(k):
    cfg = load_config(CONFIGS / f"sgdn_resnet101_k{k}.yaml")
    assert cfg.model.num_angle_bins == k
    assert cfg.model.backbone == "resnet101" and cfg.model.input_size == 320
    assert cfg.model.pretrained == "imagenet"
    assert cfg.train.batch_size == 12 and cfg.train.epochs == 1500
    assert cfg.train.lr_milestones == (200, 500, 800, 1000)


def test_cpu_small_config_is_consistent():
    cfg = load_config(CONFIGS / "cpu_small.yaml")
    assert cfg.train.device == "cpu"
    assert cfg.data.augment.crop_size == cfg.model.input_size
    assert cfg.model.input_size % 16 == 0


def test_word_booleans_in_overrides_stay_strings():
    from sgdn.config import load_config

    cfg = load_config(None, ["train.amp=off", "train.channels_last=false"])
    assert cfg.train.amp == "off" and cfg.train.channels_last is False


def test_unquoted_word_boolean_in_yaml_says_to_quote(tmp_path):
    import pytest

    from sgdn.config import load_config

    path = tmp_path / "c.yaml"
    path.write_text("train:\n  amp: off\n")
    with pytest.raises(ValueError, match="quote"):
        load_config(path)


def test_a_key_written_twice_is_refused_with_its_lines(tmp_path):
    path = tmp_path / "twice.yaml"
    path.write_text("train:\n  lr: 1.0e-3\n  epochs: 3\n  lr: 2.0e-3\n")
    with pytest.raises(ValueError, match=r"twice.yaml: .*'lr' appears twice \(lines 2 and 4\)"):
        load_config(path)
    path.write_text("train:\n  lr: 2.0e-3\n  epochs: 3\n")
    assert load_config(path).train.lr == 2.0e-3
