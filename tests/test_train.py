"""Training: checkpoints, fit's run directory, resume, determinism, non-finite loss stops."""

from __future__ import annotations

import csv
import dataclasses
import math

import numpy as np
import pytest
import torch

from sgdn.checkpoint import load_checkpoint, rng_state, set_rng_state
from sgdn.config import ExperimentConfig, config_to_dict, load_config
from sgdn.data.sample import GraspLabel, GroundTruth, Sample
from sgdn.geometry import DEFAULT_BASE_PX
from sgdn.train import fit, load_model, save_checkpoint

SIZE = 64


class FakeScenes:
    """A bright bar on a dark background, graspable across its middle (the dataset contract)."""

    name = "fake"
    num_dropped_rectangles = 0
    gripper_base_px = None

    def __init__(self, num: int = 8, seed: int = 0):
        rng = np.random.default_rng(seed)
        self.params = [
            (rng.uniform(24, 40), rng.uniform(24, 40), rng.uniform(0, math.pi)) for _ in range(num)
        ]
        self.image_ids = [f"fake{i:03d}" for i in range(num)]

    def __len__(self) -> int:
        return len(self.image_ids)

    def __getitem__(self, index: int) -> Sample:
        x, y, angle = self.params[index]
        image = np.full((SIZE + 16, SIZE + 16, 3), 30, np.uint8)
        label = GraspLabel.empty(SIZE + 16, SIZE + 16)
        rows, cols = np.mgrid[0 : SIZE + 16, 0 : SIZE + 16]
        along = (cols - x) * math.cos(angle) - (rows - y) * math.sin(angle)
        across = (cols - x) * math.sin(angle) + (rows - y) * math.cos(angle)
        image[(np.abs(along) < 14) & (np.abs(across) < 5)] = (200, 180, 60)
        grasp = (np.abs(along) < 3) & (np.abs(across) < 2)
        label.confidence[grasp] = 1
        label.angles[0][grasp] = (angle + math.pi / 2) % (2 * math.pi)
        label.angles[1][grasp] = (angle + 3 * math.pi / 2) % (2 * math.pi)
        label.width[grasp] = 20.0
        rect = np.array([[x, y, (angle + math.pi / 2) % (2 * math.pi), 20.0, 40.0]])
        return Sample(self.image_ids[index], image, rect, directional=False, label=label)

    def ground_truth(self, image_id: str) -> GroundTruth:
        return self[self.image_ids.index(image_id)].ground_truth()

    def object_id(self, image_id: str) -> str:
        return image_id


def tiny_config(**train) -> ExperimentConfig:
    overrides = [
        "model.backbone=resnet18",
        "model.num_angle_bins=12",
        f"model.input_size={SIZE}",
        "model.aspp_channels=16",
        "model.low_level_channels=8",
        "model.head_channels=8",
        f"data.augment.crop_size={SIZE}",
        "train.batch_size=2",
        "train.epochs=2",
        "train.max_steps_per_epoch=2",
        "train.val_every=1",
        "train.num_workers=0",
        "train.device=cpu",
        "train.lr=0.001",
    ] + [f"train.{k}={v}" for k, v in train.items()]
    return load_config(None, overrides)


def _weights(model) -> torch.Tensor:
    return torch.cat([p.detach().flatten() for p in model.parameters()])


def test_checkpoint_round_trip_weights_only(tmp_path):
    cfg = tiny_config()
    from sgdn.model import build_model

    model = build_model(cfg.model)
    optimizer = torch.optim.Adam(model.parameters())
    scheduler = torch.optim.lr_scheduler.MultiStepLR(optimizer, [1])
    path = save_checkpoint(tmp_path / "c.pt", model, optimizer, scheduler, 3, cfg, {"a": 1})
    raw = torch.load(path, weights_only=True)
    assert raw["epoch"] == 3 and raw["config"] == config_to_dict(cfg) and raw["extra"] == {"a": 1}
    assert isinstance(raw["sgdn_version"], str)
    loaded, loaded_cfg = load_model(path)
    assert loaded_cfg == cfg
    assert torch.equal(_weights(loaded), _weights(model))
    assert not loaded.training
    assert not list(tmp_path.glob(".*.tmp"))  # the atomic writer left no temporary file
    with pytest.raises(ValueError, match="not an sgdn checkpoint"):
        torch.save({"model": {}}, tmp_path / "x.pt")
        load_checkpoint(tmp_path / "x.pt")


def test_rng_state_round_trip():
    state = rng_state()
    first = (torch.rand(3), np.random.rand(3), __import__("random").random())
    set_rng_state(state)
    again = (torch.rand(3), np.random.rand(3), __import__("random").random())
    assert torch.equal(first[0], again[0]) and np.array_equal(first[1], again[1])
    assert first[2] == again[2]


def test_fit_writes_the_run_directory_and_resumes_exactly(tmp_path):
    data = dict(train_dataset=FakeScenes(6, seed=1), val_dataset=FakeScenes(3, seed=2))
    lines: list[str] = []
    straight = fit(tiny_config(), tmp_path / "a", progress=False, log=lines.append, **data)
    run = tmp_path / "a"
    for name in ("config.yaml", "metrics.csv", "curves.png", "splits/train.txt", "splits/val.txt"):
        assert (run / name).is_file(), name
    assert (run / "checkpoints" / "last.pt").is_file() and (
        run / "checkpoints" / "best.pt"
    ).is_file()
    assert list((run / "tensorboard").iterdir())
    # the stored config is the run's, with the gripper base resolved when the run started
    resolved = tiny_config()
    resolved = dataclasses.replace(
        resolved, data=dataclasses.replace(resolved.data, gripper_base_px=DEFAULT_BASE_PX)
    )
    assert load_config(run / "config.yaml") == resolved
    assert (run / "splits" / "val.txt").read_text().split() == FakeScenes(3).image_ids
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    assert all(0.0 <= float(r["val_accuracy"]) <= 1.0 for r in rows)
    assert lines[0].startswith("training sgdn: resnet18, k = 12, 64 px, on cpu (float32)")
    assert len(lines) == 3 and lines[1].startswith("epoch 1/2  loss ") and "val acc" in lines[1]

    # an interrupted run (1 epoch), resumed to 2 epochs, ends with the same weights; resuming
    # reads no weight file but the checkpoint (here: backbone weights that are gone)
    fit(tiny_config(epochs=1), tmp_path / "b", progress=False, log=lines.append, **data)
    gone = tiny_config()
    gone = dataclasses.replace(
        gone, model=dataclasses.replace(gone.model, backbone_weights=str(tmp_path / "gone.pt"))
    )
    resumed = fit(gone, tmp_path / "b", resume=True, progress=False, log=lines.append, **data)
    assert torch.equal(_weights(resumed["model"]), _weights(straight["model"]))
    assert [r["epoch"] for r in resumed["history"]] == [1, 2]
    assert len(list(csv.DictReader((tmp_path / "b" / "metrics.csv").open()))) == 2


def test_a_run_starts_from_another_runs_weights(tmp_path):
    from sgdn.checkpoint import load_init_weights
    from sgdn.model import build_model

    data = dict(train_dataset=FakeScenes(4, seed=1), val_dataset=FakeScenes(2, seed=2))
    first = fit(tiny_config(epochs=1), tmp_path / "a", progress=False, log=print, **data)
    source = tmp_path / "a" / "checkpoints" / "last.pt"
    cfg = tiny_config(epochs=1)
    start = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, init_weights=str(source)))
    fresh = load_init_weights(build_model(start.model), source, start.model)
    assert torch.equal(_weights(fresh), _weights(first["model"]))
    lines: list[str] = []
    fit(start, tmp_path / "b", progress=False, log=lines.append, **data)
    assert f"network weights from {source}" in lines
    other = dataclasses.replace(start.model, num_angle_bins=6)
    with pytest.raises(ValueError, match=r"init_weights .*tensor 'predictor.angle"):
        fit(dataclasses.replace(start, model=other), tmp_path / "c", progress=False, **data)


def test_training_is_deterministic_given_the_seed(tmp_path):
    data = dict(train_dataset=FakeScenes(4), val_dataset=FakeScenes(2, seed=3))
    cfg = tiny_config(epochs=1, val_every=5)
    one = fit(cfg, tmp_path / "one", progress=False, log=lambda s: None, **data)
    two = fit(cfg, tmp_path / "two", progress=False, log=lambda s: None, **data)
    assert torch.equal(_weights(one["model"]), _weights(two["model"]))
    other = fit(
        tiny_config(epochs=1, seed=7), tmp_path / "c", progress=False, log=lambda s: None, **data
    )
    assert not torch.equal(_weights(one["model"]), _weights(other["model"]))


class HugeWidths(FakeScenes):
    """Labels whose width overflows float16 targets: the width loss is infinite."""

    def __getitem__(self, index: int) -> Sample:
        sample = super().__getitem__(index)
        sample.label.width[sample.label.confidence > 0] = 1e5
        return sample


def test_non_finite_loss_stops_naming_the_term(tmp_path):
    data = dict(train_dataset=HugeWidths(4), val_dataset=FakeScenes(2))
    with pytest.raises(FloatingPointError, match="non-finite width loss"):
        fit(tiny_config(epochs=1), tmp_path / "r", progress=False, log=lambda s: None, **data)
    assert not list((tmp_path / "r").rglob("*.pt"))  # no checkpoint of the non-finite model


def test_input_size_and_crop_must_agree(tmp_path):
    cfg = load_config(None, ["model.backbone=resnet18", "model.input_size=64"])
    with pytest.raises(ValueError, match="crop_size"):
        fit(cfg, tmp_path, train_dataset=FakeScenes(4), val_dataset=FakeScenes(2))


def test_validation_maps_grasps_back_to_original_pixels():
    """Outputs equal to the targets (an oracle) score 100 %; shifted ones fail the metric."""
    from sgdn.data.pipeline import GraspTargetDataset
    from sgdn.data.transforms import build_eval_transform
    from sgdn.decoding import GraspDecoder
    from sgdn.encoding import encode_width, expand_angle_targets
    from sgdn.metric import evaluate_predictions
    from sgdn.model import GraspOutputs

    scenes = FakeScenes(4, seed=4)
    items = GraspTargetDataset(scenes, build_eval_transform(SIZE, "center"))
    batch = torch.utils.data.default_collate([items[i] for i in range(4)])
    assert not torch.allclose(batch["affine"][:, :, 2], torch.zeros(4, 2))  # a real crop
    grasp = batch["confidence"].float()
    outputs = GraspOutputs(
        torch.stack([-10 * grasp, 10 * grasp], 1),
        20 * expand_angle_targets(batch["angles"], batch["any_angle"], 12) - 10,
        encode_width(batch["width"].float()).unsqueeze(1),
    )
    truth = {i: scenes.ground_truth(i) for i in scenes.image_ids}
    decoder = GraspDecoder(confidence_threshold=0.5, base_px=40.0)

    def predictions(out):
        return dict(zip(scenes.image_ids, decoder.grasps(out, batch["affine"]), strict=True))

    assert evaluate_predictions(predictions(outputs), truth)["accuracy"] == 1.0
    shifted = outputs._replace(confidence=outputs.confidence.roll(12, dims=-1))
    assert evaluate_predictions(predictions(shifted), truth)["accuracy"] < 1.0


@pytest.mark.gpu
@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_bf16_channels_last_training_on_gpu(tmp_path):
    cfg = tiny_config(epochs=1, device="cuda", amp="bf16", channels_last=True)
    data = dict(train_dataset=FakeScenes(4), val_dataset=FakeScenes(2))
    result = fit(cfg, tmp_path, progress=False, log=lambda s: None, **data)
    assert math.isfinite(result["history"][-1]["train_total"])
    assert next(result["model"].parameters()).is_cuda


def test_fit_on_synthetic_scenes_through_the_real_pipeline(tmp_path, capsys):
    from sgdn.cli import main
    from sgdn.data.synth import SynthConfig, SynthDataset
    from sgdn.train.trainer import resolve_gripper_base

    scenes = SynthDataset(8, seed=0, cfg=SynthConfig(image_size=SIZE, max_objects=2))
    cfg = tiny_config(epochs=1)
    assert resolve_gripper_base(cfg, scenes).data.gripper_base_px == pytest.approx(40 * SIZE / 320)
    result = fit(cfg, tmp_path / "run", dataset=scenes, progress=False, log=lambda s: None)
    row = result["history"][-1]
    assert row["val_images"] == 2 and 0.0 <= row["val_accuracy"] <= 1.0
    state = load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt")
    assert state["config"]["data"]["gripper_base_px"] == pytest.approx(40 * SIZE / 320)
    train_ids = (tmp_path / "run" / "splits" / "train.txt").read_text().split()
    val_ids = (tmp_path / "run" / "splits" / "val.txt").read_text().split()
    assert len(train_ids) == 6 and not set(train_ids) & set(val_ids)

    # the same through the command line, then resumed for one more epoch
    args = ["train", "--data", f"synth:8:0:{SIZE}", "--out", str(tmp_path / "cli"), "--no-progress"]
    overrides = [f"model.{k}" for k in ("backbone=resnet18", "num_angle_bins=12")] + [
        f"model.input_size={SIZE}", f"data.augment.crop_size={SIZE}", "model.aspp_channels=16",
        "model.low_level_channels=8", "model.head_channels=8", "train.batch_size=2",
        "train.max_steps_per_epoch=1", "train.num_workers=0", "train.device=cpu",
    ]  # fmt: skip
    config = tmp_path / "exp.yaml"
    config.write_text("train:\n  epochs: 1\n")
    assert main([*args, "--config", str(config), *overrides]) == 0
    assert "done: 1 epochs" in capsys.readouterr().out
    assert (
        main(["train", "--resume", str(tmp_path / "cli"), "--no-progress", "train.epochs=2"]) == 0
    )
    output = capsys.readouterr().out
    assert "resuming" in output and "epoch 2/2" in output
    assert len((tmp_path / "cli" / "metrics.csv").read_text().splitlines()) == 3


def test_augmentation_depends_on_seed_epoch_and_image_not_on_workers():
    from sgdn.runtime import make_runtime
    from sgdn.train.loaders import target_datasets, train_loader

    scenes = FakeScenes(4)

    def batches(workers: int, epoch: int) -> list[torch.Tensor]:
        cfg = tiny_config(num_workers=workers)
        train, _ = target_datasets(cfg, scenes, scenes, [0, 1, 2, 3], [0])
        loader = train_loader(train, make_runtime(cfg.train), cfg)
        loader.sampler.set_epoch(epoch)
        return [(b["index"], b["image"]) for b in loader]

    main_process, workers = batches(0, 1), batches(2, 1)
    for (i0, im0), (i1, im1) in zip(main_process, workers, strict=True):
        assert torch.equal(i0, i1) and torch.equal(im0, im1)
    other_epoch = batches(0, 2)
    assert not all(torch.equal(a[1], b[1]) for a, b in zip(main_process, other_epoch, strict=True))
