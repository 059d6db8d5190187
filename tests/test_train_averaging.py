"""Weight averaging (train.ema_decay) and repeated training images (data.train_repeats)."""

from __future__ import annotations

import pytest
import torch
from tests.test_train import FakeScenes, _weights, tiny_config
from torch import nn

from sgdn.checkpoint import load_checkpoint
from sgdn.config import load_config
from sgdn.data.dataset import ConcatDataset
from sgdn.train import fit
from sgdn.train.averaging import AVERAGED_STEPS, TRAIN_WEIGHTS, WeightAverage
from sgdn.train.loaders import repeats_of, training_source


def _net() -> nn.Module:
    torch.manual_seed(0)
    return nn.Sequential(nn.Linear(2, 2), nn.BatchNorm1d(2))


def test_the_average_follows_the_moving_average_by_hand():
    net = _net()
    average = WeightAverage(net, decay=0.75)
    with torch.no_grad():
        net[0].weight.fill_(4.0)
        net[1].running_mean.fill_(8.0)
    average.update()  # the first step copies
    assert torch.equal(average.module[0].weight, torch.full((2, 2), 4.0))
    with torch.no_grad():
        net[0].weight.fill_(0.0)
        net[1].running_mean.fill_(0.0)
    average.update()  # 0.75 * 4 + 0.25 * 0 = 3; the BatchNorm statistics alike: 6
    assert torch.allclose(average.module[0].weight, torch.full((2, 2), 3.0))
    assert torch.allclose(average.module[1].running_mean, torch.full((2,), 6.0))
    assert torch.equal(net[0].weight, torch.zeros(2, 2))  # the trained weights untouched
    extra = average.extra_state()
    assert extra[AVERAGED_STEPS] == 2 and torch.equal(
        extra[TRAIN_WEIGHTS]["0.weight"], net[0].weight
    )


def test_a_decay_outside_zero_one_is_refused():
    with pytest.raises(ValueError, match="ema_decay must be in"):
        WeightAverage(_net(), decay=1.0)
    with pytest.raises(ValueError, match="train.ema_decay must be in"):
        load_config(None, ["train.ema_decay=1.5"])


def test_fit_saves_the_average_and_resumes_exactly(tmp_path):
    data = dict(train_dataset=FakeScenes(6, seed=1), val_dataset=FakeScenes(3, seed=2))
    quiet = dict(progress=False, log=lambda line: None)
    cfg = tiny_config(ema_decay=0.5)
    straight = fit(cfg, tmp_path / "a", **data, **quiet)
    state = load_checkpoint(tmp_path / "a" / "checkpoints" / "last.pt")
    trained = state["extra"][TRAIN_WEIGHTS]
    assert state["extra"][AVERAGED_STEPS] == 4  # 2 epochs x 2 steps
    # the checkpoint's model (what eval, predict and serve load) is the average, not the last
    differs = [
        k for k, v in trained.items() if v.is_floating_point() and not v.equal(state["model"][k])
    ]
    assert differs
    saved = torch.cat(
        [state["model"][k].flatten() for k, _ in straight["model"].named_parameters()]
    )
    assert torch.equal(saved, _weights(straight["model"]))

    fit(tiny_config(ema_decay=0.5, epochs=1), tmp_path / "b", **data, **quiet)
    resumed = fit(cfg, tmp_path / "b", resume=True, **data, **quiet)
    assert torch.equal(_weights(resumed["model"]), _weights(straight["model"]))
    again = load_checkpoint(tmp_path / "b" / "checkpoints" / "last.pt")["extra"][TRAIN_WEIGHTS]
    assert all(torch.equal(again[k], trained[k]) for k in trained)
    # a run without the average cannot silently resume from one written with it
    with pytest.raises(ValueError, match="same train.ema_decay"):
        fit(tiny_config(), tmp_path / "b", resume=True, **data, **quiet)


def test_train_repeats_list_each_part_that_many_times():
    joint = ConcatDataset([FakeScenes(3), _Renamed(FakeScenes(2), "other")])
    assert repeats_of(joint, [0, 2, 3, 4], [2, 1]) == [2, 2, 1, 1]
    assert repeats_of(joint, [0, 4], None) == [1, 1]
    assert repeats_of(FakeScenes(3), [0, 1], [3]) == [3, 3]
    with pytest.raises(ValueError, match=r"names 1 part\(s\), but the data has 2"):
        repeats_of(joint, [0], [2])
    with pytest.raises(ValueError, match="train_repeats must be a list of integers >= 1"):
        load_config(None, ["data.train_repeats=[0,1]"])


def test_training_source_repeats_the_split_and_adds_extra_scenes_once():
    joint = ConcatDataset([FakeScenes(3), _Renamed(FakeScenes(2), "other")])
    cfg = load_config(None, ["data.train_repeats=[2,1]", "data.extra_train=synth:2:0:64"])
    source, indices, _ = training_source(cfg, joint, [0, 1, 3])
    assert len(source) == 3 + 2  # the split's images, then the extra scenes
    ids = [source.image_ids[i] for i in indices]
    assert ids[:5] == ["fake000", "fake000", "fake001", "fake001", "other000"]
    assert len(ids) == 7 and len(set(ids[5:])) == 2  # each extra scene once


def test_fit_logs_the_copies_and_writes_each_image_once(tmp_path):
    import dataclasses

    joint = ConcatDataset([FakeScenes(3), _Renamed(FakeScenes(2), "other")])
    cfg = tiny_config(epochs=1)
    cfg = dataclasses.replace(
        cfg, data=dataclasses.replace(cfg.data, split="none", train_repeats=(2, 1))
    )
    lines: list[str] = []
    fit(cfg, tmp_path / "run", dataset=joint, progress=False, log=lines.append)
    assert "; 5 train (8 an epoch) / 5 validation images;" in lines[0]
    written = (tmp_path / "run" / "splits" / "train.txt").read_text().split()
    assert written == ["fake000", "fake001", "fake002", "other000", "other001"]


class _Renamed:
    """A dataset with its image ids prefixed otherwise (so two can be joined)."""

    def __init__(self, dataset, prefix: str) -> None:
        self.dataset, self.name = dataset, prefix
        self.image_ids = [i.replace("fake", prefix) for i in dataset.image_ids]
        self.gripper_base_px = dataset.gripper_base_px
        self.num_dropped_rectangles = 0

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, index):
        sample = self.dataset[index]
        sample.image_id = self.image_ids[index]
        return sample

    def ground_truth(self, image_id: str):
        return self[self.image_ids.index(image_id)].ground_truth()

    def object_id(self, image_id: str) -> str:
        return image_id
