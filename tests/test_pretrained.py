"""The models that ship inside sgdn: registry, sha256 check on load, float16 export, and
``sgdn predict / eval --model NAME``."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import write_tiny_checkpoint
from sgdn import pretrained
from sgdn.cli import main


def _small_checkpoint(path):
    """An efficientnet_lite0 SGDN with narrow heads and random weights (about 3 M values)."""
    from sgdn.checkpoint import save_checkpoint
    from sgdn.config import load_config
    from sgdn.model import build_model

    torch.manual_seed(1)
    config = Path(__file__).resolve().parents[1] / "configs" / "tabletop_small.yaml"
    cfg = load_config(config, ["model.pretrained=null"])
    return save_checkpoint(path, build_model(cfg.model), None, None, 0, cfg)


def test_export_stores_float16_and_loads_back(tmp_path):
    from sgdn.checkpoint import load_checkpoint, load_model

    source = _small_checkpoint(tmp_path / "small-fp32.pt")
    info = pretrained.export_pretrained(source, tmp_path / "small.pt")
    assert info["sha256"] == pretrained.sha256_of(tmp_path / "small.pt")
    assert info["bytes"] < 0.6 * source.stat().st_size
    state = load_checkpoint(tmp_path / "small.pt")
    assert state["model"]["predictor.angle.0.weight"].dtype == torch.float16
    assert state["optimizer"] is None
    model, _ = load_model(tmp_path / "small.pt")
    original = load_checkpoint(source)["model"]["predictor.angle.0.weight"]
    loaded = model.state_dict()["predictor.angle.0.weight"]
    torch.testing.assert_close(loaded, original, atol=1e-3, rtol=1e-3)
    too_big = write_tiny_checkpoint(tmp_path / "big.pt", 36, seed=1)  # 256-wide heads
    with pytest.raises(ValueError, match="over the 25 MiB limit"):
        pretrained.export_pretrained(too_big, tmp_path / "big-fp16.pt")
    assert not (tmp_path / "big-fp16.pt").exists()


def test_export_can_store_another_decoding_with_the_same_weights(tmp_path):
    from sgdn.checkpoint import checkpoint_config, load_checkpoint

    source = _small_checkpoint(tmp_path / "small-fp32.pt")
    pretrained.export_pretrained(source, tmp_path / "a.pt")
    pretrained.export_pretrained(tmp_path / "a.pt", tmp_path / "b.pt", {"sigma": 1.5})
    a, b = load_checkpoint(tmp_path / "a.pt"), load_checkpoint(tmp_path / "b.pt")
    assert checkpoint_config(b).detect.sigma == 1.5
    assert checkpoint_config(b).train.lr == checkpoint_config(a).train.lr
    assert all(torch.equal(a["model"][k], b["model"][k]) for k in a["model"])
    with pytest.raises(ValueError, match="detect.sigma must be >= 0"):
        pretrained.export_pretrained(source, tmp_path / "c.pt", {"sigma": -1})
    assert not (tmp_path / "c.pt").exists()


def test_unknown_and_damaged_models_are_refused(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="known models"):
        pretrained.entry("no-such-model")
    fake = tmp_path / "fake.pt"
    fake.write_bytes(b"not the registered file")
    entry = pretrained.PretrainedModel("fake", "fake.pt", "0" * 64, 23, "test")
    monkeypatch.setattr(pretrained, "FOLDER", tmp_path)
    monkeypatch.setitem(pretrained.REGISTRY, "fake", entry)
    with pytest.raises(ValueError, match="sha256"):
        pretrained.model_path("fake")
    monkeypatch.setitem(pretrained.REGISTRY, "gone", dataclasses.replace(entry, file="gone.pt"))
    with pytest.raises(FileNotFoundError, match="missing"):
        pretrained.model_path("gone")


def test_every_shipped_model_has_its_card_size_and_sha256():
    assert "tabletop-small" in pretrained.available()
    for name in pretrained.available():
        model = pretrained.entry(name)
        assert model.path.stat().st_size == model.bytes <= pretrained.MAX_BYTES
        assert pretrained.model_path(name) == model.path  # the sha256 matches
        text = pretrained.card(name)
        for needed in ("## Data", "## Recipe", "## Reproduce", "## Accuracy"):
            assert needed in text, f"{name}.md lacks {needed}"


def test_from_pretrained_detects_on_an_image():
    from sgdn.detect.detector import GraspDetector

    detector = GraspDetector.from_pretrained("tabletop-small")
    image = np.full((240, 320, 3), 220, np.uint8)
    image[100:140, 120:220] = 30  # a dark bar on a white table
    found = detector.detect(image)
    assert found.best is not None and 100 <= found.best.x <= 240


def test_predict_and_eval_with_a_named_model(tmp_path, capsys, cornell_samples):
    image = cornell_samples / "01" / "pcd0100r.png"
    assert main(["predict", "--model", "tabletop-small", str(image), "--out", str(tmp_path)]) == 0
    written = json.loads((tmp_path / "pcd0100r.json").read_text())
    grasp = written["grasps"][0]
    # on the remote control: its labelled grasps are centred at x 280-290, y 270-335
    assert 260 <= grasp["x"] <= 310 and 250 <= grasp["y"] <= 370
    assert main(["predict", "--model", "nope", str(image), "--out", str(tmp_path / "b")]) == 2
    assert "known models" in capsys.readouterr().err


def test_serve_sim_and_label_take_a_shipped_model_name():
    from sgdn.cli import build_parser
    from sgdn.commands._options import checkpoint_path
    from sgdn.commands.label import assist_source

    parser = build_parser()
    shipped = str(pretrained.model_path("tabletop-small"))
    assert checkpoint_path(parser.parse_args(["serve", "--model", "tabletop-small"])) == shipped
    assert checkpoint_path(parser.parse_args(["sim", "--model", "tabletop-small"])) == shipped
    assert checkpoint_path(parser.parse_args(["serve", "--checkpoint", "a.pt"])) == "a.pt"
    assert checkpoint_path(parser.parse_args(["sim"])) is None
    assert assist_source("tabletop-small") == shipped
    assert assist_source("geometric") == "geometric"
    with pytest.raises(ValueError, match="tabletop-small"):
        assist_source("no-such-model")
    with pytest.raises(SystemExit):  # one of the two, not both
        parser.parse_args(["serve", "--model", "tabletop-small", "--checkpoint", "a.pt"])
    with pytest.raises(ValueError, match="known models"):
        checkpoint_path(parser.parse_args(["serve", "--model", "nope"]))


def test_tabletop_small_was_trained_with_the_shipped_config():
    """The card says: configs/tabletop_small.yaml as shipped in this version of sgdn, in two
    steps: from ImageNet alone (``model.init_weights=null``), then fine-tuned from that model
    with the config's zoom range (the shipped config names its start, the earlier model)."""
    from dataclasses import asdict

    from sgdn.checkpoint import checkpoint_config, load_checkpoint
    from sgdn.config import load_config

    shipped = checkpoint_config(load_checkpoint(pretrained.model_path("tabletop-small")))
    config = load_config(Path(__file__).resolve().parents[1] / "configs" / "tabletop_small.yaml")
    assert config.model.init_weights == shipped.model.init_weights == "tabletop-small"
    assert asdict(shipped.model) == asdict(config.model)
    assert asdict(shipped.data.augment) == asdict(config.data.augment)  # zoom 0.5-2 included
    card = pretrained.card("tabletop-small")
    reproduce = card.split("## Reproduce", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    assert "model.init_weights=null" in reproduce and "--init-weights" in reproduce
    step2 = reproduce.split("--init-weights", 1)[1]  # the command that made the shipped file
    assert f"train.epochs={shipped.train.epochs} " in step2
    assert float(step2.split("train.lr=", 1)[1].split()[0]) == shipped.train.lr
    assert f'"train.lr_milestones={list(shipped.train.lr_milestones)}"'.replace(" ", "") in step2
    assert shipped.data.region_opening_fraction == config.data.region_opening_fraction
    # the shipped file's train.* decoding keys (an earlier release) read as its detect section
    assert asdict(shipped.detect) == asdict(config.detect)


def test_the_card_names_the_data_weighting_the_model_was_trained_with():
    from sgdn.checkpoint import checkpoint_config, load_checkpoint

    shipped = checkpoint_config(load_checkpoint(pretrained.model_path("tabletop-small")))
    repeats = shipped.data.train_repeats
    card = pretrained.card("tabletop-small")
    if repeats is not None:
        assert f"data.train_repeats=[{','.join(str(r) for r in repeats)}]" in card
    assert shipped.train.ema_decay == 0.0 or f"train.ema_decay={shipped.train.ema_decay:g}" in card


def test_a_run_fine_tunes_a_shipped_model_named_as_its_init_weights(tmp_path):
    """``--init-weights tabletop-small``: the run starts from the shipped (sha256-checked)
    weights; a file of that name would win; neither is refused naming both."""
    from tests.test_train import FakeScenes

    from sgdn.checkpoint import load_init_weights, load_model
    from sgdn.config import load_config
    from sgdn.model import build_model
    from sgdn.train import fit

    shipped = pretrained.model_path("tabletop-small")
    assert pretrained.weights_file("tabletop-small") == shipped
    assert pretrained.weights_file(str(tmp_path)) == tmp_path
    config = Path(__file__).resolve().parents[1] / "configs" / "tabletop_small.yaml"
    settings = [
        "model.pretrained=null", "model.init_weights=tabletop-small", "model.input_size=64",
        "data.augment.crop_size=64", "train.epochs=1", "train.max_steps_per_epoch=1",
        "train.batch_size=2", "train.num_workers=0", "train.val_every=5",
    ]  # fmt: skip
    cfg = load_config(config, settings)
    start = load_init_weights(build_model(cfg.model), shipped, cfg.model)
    reference, _ = load_model(shipped)
    expected = reference.state_dict()
    assert all(torch.equal(t, expected[k]) for k, t in start.state_dict().items())
    lines: list[str] = []
    data = dict(train_dataset=FakeScenes(2, seed=1), val_dataset=FakeScenes(2, seed=2))
    fit(cfg, tmp_path / "tuned", progress=False, log=lines.append, **data)
    assert f"network weights from tabletop-small ({shipped})" in lines
    unknown = load_config(config, [*settings, "model.init_weights=no-such-model"])
    with pytest.raises(FileNotFoundError, match="no-such-model: no such .*known models"):
        fit(unknown, tmp_path / "unknown", progress=False, log=lines.append, **data)


def test_the_configs_start_refuses_another_network_and_says_how_to_do_without_it():
    """configs/tabletop_small.yaml starts from tabletop-small: a run of another network (here
    72 angle classes) is refused naming the tensor and ``model.init_weights=null``."""
    from sgdn.checkpoint import load_init_weights
    from sgdn.config import load_config
    from sgdn.model import build_model

    config = Path(__file__).resolve().parents[1] / "configs" / "tabletop_small.yaml"
    cfg = load_config(config, ["model.pretrained=null", "model.num_angle_bins=72"])
    shipped = pretrained.weights_file(cfg.model.init_weights)
    with pytest.raises(ValueError, match=r"predictor\.angle.*model\.init_weights=null"):
        load_init_weights(build_model(cfg.model), shipped, cfg.model)


def test_a_split_of_the_data_the_start_trained_on_is_named():
    """The config starts from tabletop-small, trained on both sample folders: a run that splits
    one of them (from any directory) validates on images its start has seen, and says so; its
    own photos, or every image training (split none), or no start, raise nothing."""
    from sgdn.checkpoint import trained_on, validation_seen_by_start
    from sgdn.config import load_config

    shipped = pretrained.model_path("tabletop-small")
    assert "synth:60:1:480:tabletop" in trained_on(shipped)
    config = Path(__file__).resolve().parents[1] / "configs" / "tabletop_small.yaml"
    samples = "cornell:/elsewhere/cornell-samples/"
    mine = "cornell:/data/my_photos"

    def seen(spec: str, split: str) -> list[str]:
        cfg = load_config(config, [f"data.spec={spec}", f"data.split={split}"])
        return validation_seen_by_start(cfg, shipped)

    assert seen(samples, "object-wise") == [samples]
    assert seen(f"{mine}+{samples}", "image-wise") == [samples]
    assert seen(mine, "object-wise") == []
    assert seen(samples, "none") == []
    assert seen("synth:60:1:480:tabletop", "object-wise") == ["synth:60:1:480:tabletop"]
    assert seen("synth:60:2:480:tabletop", "object-wise") == []


def test_a_start_that_held_the_data_out_is_not_named(tmp_path):
    """A start trained on a split of the samples (a cross-validation fold's start) saw only its
    own training part of them, which depends on the split: not named; its extra_train is."""
    from sgdn.checkpoint import load_checkpoint, trained_on
    from sgdn.io import atomic_torch_save

    state = load_checkpoint(pretrained.model_path("tabletop-small"))
    data = {**state["config"]["data"], "split": "object-wise", "extra_train": "synth:8:1"}
    start = atomic_torch_save(
        tmp_path / "fold.pt", {**state, "config": {**state["config"], "data": data}}
    )
    assert trained_on(start) == ["synth:8:1"]


def test_a_start_whose_config_cannot_be_read_is_not_checked(tmp_path):
    from sgdn.checkpoint import load_checkpoint, validation_seen_by_start
    from sgdn.config import load_config
    from sgdn.io import atomic_torch_save

    state = load_checkpoint(pretrained.model_path("tabletop-small"))
    odd = {**state["config"], "data": {**state["config"]["data"], "no_such_key": 1}}
    start = atomic_torch_save(tmp_path / "old.pt", {**state, "config": odd})
    config = Path(__file__).resolve().parents[1] / "configs" / "tabletop_small.yaml"
    cfg = load_config(config, ["data.spec=cornell:x/cornell-samples", "data.split=object-wise"])
    assert validation_seen_by_start(cfg, start) == []
