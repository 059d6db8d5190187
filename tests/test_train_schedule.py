"""The learning-rate schedule and the time budget (sgdn.train.schedule): milestones by epoch
exactly as torch's MultiStepLR, kept in checkpoints (also those of earlier releases); a budget
cuts a run without moving its milestones, and a run inside its budget is the run without one;
the removed train.budget_schedule is refused in a config file."""

from __future__ import annotations

import pytest
import torch

from sgdn.checkpoint import load_checkpoint
from sgdn.config import config_from_dict, load_config
from sgdn.train import fit
from sgdn.train.schedule import TimeBudget, milestone_schedule
from test_train import FakeScenes, _weights, tiny_config


def _optimizer(lr: float = 1.0) -> torch.optim.Optimizer:
    return torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=lr)


def _lr(schedule) -> float:
    return schedule.optimizer.param_groups[0]["lr"]


def test_epoch_milestones_decay_at_their_epochs():
    schedule = milestone_schedule(_optimizer(1e-3), [26, 20], 0.3)
    rates = []
    for _ in range(30):
        rates.append(_lr(schedule))
        schedule.optimizer.step()
        schedule.step()
    assert rates[19] == pytest.approx(1e-3) and rates[20] == pytest.approx(3e-4)
    assert rates[25] == pytest.approx(3e-4) and rates[26] == pytest.approx(9e-5)


def test_state_of_an_earlier_release_loads():
    """A checkpoint of the release with budget-passed milestones stored these keys."""
    earlier = {
        "epoch_milestones": [20, 26], "budget_fractions": [2 / 3, 26 / 30], "gamma": 0.3,
        "passed_by_time": 0, "base_lrs": [1.0], "last_epoch": 21, "_step_count": 22,
        "_get_lr_called_within_step": False, "_last_lr": [0.3],
    }  # fmt: skip
    optimizer = _optimizer(0.3)
    loaded = milestone_schedule(optimizer, [20, 26], 0.3)
    loaded.load_state_dict(earlier)
    for _ in range(5):  # epochs 22 .. 26: the second milestone at 26
        optimizer.step()
        loaded.step()
    assert loaded.last_epoch == 26 and _lr(loaded) == pytest.approx(0.09)


def test_time_budget_fraction():
    budget = TimeBudget.minutes(2.0, started=0.0)
    assert budget.seconds == 120.0 and budget.used() > 1  # started in 1970
    assert TimeBudget.minutes(None, 0.0) is None


def test_a_budget_cuts_the_run_and_keeps_the_milestones_by_epoch(tmp_path):
    data = dict(train_dataset=FakeScenes(4, seed=1), val_dataset=FakeScenes(2, seed=2))
    cfg = tiny_config(epochs=30, lr_milestones="[20,26]", max_minutes=1e-6)
    summary = fit(cfg, tmp_path / "cut", progress=False, log=lambda s: None, **data)
    assert summary["stopped"] == "max_minutes" and summary["epochs_completed"] == 1
    state = load_checkpoint(tmp_path / "cut" / "checkpoints" / "last.pt")
    assert state["optimizer"]["param_groups"][0]["lr"] == pytest.approx(1e-3)


def test_fit_inside_its_budget_is_the_run_without_one(tmp_path):
    data = dict(train_dataset=FakeScenes(4, seed=1), val_dataset=FakeScenes(2, seed=2))
    plain = tiny_config(lr_milestones="[1]", lr_gamma=0.5, val_every=5)
    budgeted = tiny_config(lr_milestones="[1]", lr_gamma=0.5, val_every=5, max_minutes=60)
    one = fit(plain, tmp_path / "one", progress=False, log=lambda s: None, **data)
    two = fit(budgeted, tmp_path / "two", progress=False, log=lambda s: None, **data)
    assert two["stopped"] == "epochs"
    rates = [r["lr"] for r in two["history"]]
    assert rates == [r["lr"] for r in one["history"]] == pytest.approx([1e-3, 5e-4])
    assert torch.equal(_weights(one["model"]), _weights(two["model"]))


def test_budget_schedule_was_removed(tmp_path):
    old = {"train": {"budget_schedule": True, "max_minutes": 3}}
    assert config_from_dict(old).train.max_minutes == 3  # a checkpoint's config still loads
    path = tmp_path / "old.yaml"
    path.write_text("train:\n  budget_schedule: true\n")
    with pytest.raises(ValueError, match="train.budget_schedule was removed.*experiments.md"):
        load_config(path)
