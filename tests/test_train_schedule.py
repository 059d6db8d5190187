"""The learning-rate schedule inside a time budget (sgdn.train.schedule): milestones by epoch
exactly as torch's MultiStepLR, by time when the budget comes first, never raised again, kept
in checkpoints; and fit under a budget it cannot finish in."""

from __future__ import annotations

import pytest
import torch

from sgdn.checkpoint import load_checkpoint
from sgdn.train import fit
from sgdn.train.schedule import MilestoneLR, TimeBudget
from test_train import FakeScenes, _weights, tiny_config


def _optimizer(lr: float = 1.0) -> torch.optim.Optimizer:
    return torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=lr)


def _lr(schedule: MilestoneLR) -> float:
    return schedule.optimizer.param_groups[0]["lr"]


def test_epoch_milestones_match_multisteplr():
    ours = MilestoneLR(_optimizer(1e-3), [20, 26], 0.3, epochs=30)
    torch_own = torch.optim.lr_scheduler.MultiStepLR(_optimizer(1e-3), [20, 26], gamma=0.3)
    rates = []
    for _ in range(30):
        rates.append((_lr(ours), torch_own.optimizer.param_groups[0]["lr"]))
        ours.optimizer.step()
        torch_own.optimizer.step()
        ours.step()
        torch_own.step()
    assert [a for a, _ in rates] == pytest.approx([b for _, b in rates], rel=1e-12)
    assert rates[19][0] == pytest.approx(1e-3) and rates[20][0] == pytest.approx(3e-4)
    assert rates[26][0] == pytest.approx(9e-5)


def test_milestones_pass_by_time_and_the_rate_never_rises():
    schedule = MilestoneLR(_optimizer(), [20, 26], 0.3, epochs=30)  # due at 2/3 and 13/15
    assert not schedule.pass_by_time(0.5) and _lr(schedule) == 1.0
    assert schedule.pass_by_time(0.7) and _lr(schedule) == pytest.approx(0.3)
    schedule.optimizer.step()
    schedule.step()  # epoch 1 by the epoch count: the time milestone holds
    assert _lr(schedule) == pytest.approx(0.3) and schedule.get_last_lr() == [pytest.approx(0.3)]
    assert not schedule.pass_by_time(0.75)
    assert schedule.pass_by_time(0.9) and _lr(schedule) == pytest.approx(0.09)
    for _ in range(29):  # the epochs reach the milestones later: not decayed twice
        schedule.optimizer.step()
        schedule.step()
    assert schedule.passed() == 2 and _lr(schedule) == pytest.approx(0.09)
    assert schedule.describe(10) == (
        "time budget 10 min; learning rate x 0.3 after epochs 20, 26 or 6.7, 8.7 min, "
        "whichever comes first"
    )


def test_state_round_trip_and_an_earlier_multisteplr_state():
    schedule = MilestoneLR(_optimizer(), [20, 26], 0.3, epochs=30)
    schedule.pass_by_time(0.8)
    again = MilestoneLR(_optimizer(), [20, 26], 0.3, epochs=30)
    again.load_state_dict(schedule.state_dict())
    assert again.passed_by_time == 1 and again.get_lr() == [pytest.approx(0.3)]
    earlier = torch.optim.lr_scheduler.MultiStepLR(_optimizer(), [2], gamma=0.5)
    for _ in range(3):
        earlier.optimizer.step()
        earlier.step()
    loaded = MilestoneLR(_optimizer(), [2], 0.5, epochs=4)
    loaded.load_state_dict(earlier.state_dict())  # a run saved by an earlier release
    assert loaded.last_epoch == 3 and loaded.get_lr() == [pytest.approx(0.5)]


def test_time_budget_fraction():
    budget = TimeBudget.minutes(2.0, started=0.0)
    assert budget.seconds == 120.0 and budget.used() > 1  # started in 1970
    assert TimeBudget.minutes(None, 0.0) is None


def test_fit_cut_by_its_budget_ends_on_the_last_rate(tmp_path):
    data = dict(train_dataset=FakeScenes(4, seed=1), val_dataset=FakeScenes(2, seed=2))
    cfg = tiny_config(
        epochs=30, lr_milestones="[20,26]", lr_gamma=0.3, max_minutes=1e-6, budget_schedule=True
    )
    lines: list[str] = []
    summary = fit(cfg, tmp_path / "cut", progress=False, log=lines.append, **data)
    assert lines[1].startswith("time budget 1e-06 min; learning rate x 0.3 after epochs 20, 26")
    assert summary["stopped"] == "max_minutes" and summary["epochs_completed"] == 1
    state = load_checkpoint(tmp_path / "cut" / "checkpoints" / "last.pt")
    assert state["optimizer"]["param_groups"][0]["lr"] == pytest.approx(1e-3 * 0.09)
    assert state["scheduler"]["passed_by_time"] == 2


def test_by_default_a_budget_keeps_the_milestones_by_epoch(tmp_path):
    data = dict(train_dataset=FakeScenes(4, seed=1), val_dataset=FakeScenes(2, seed=2))
    cfg = tiny_config(epochs=30, lr_milestones="[20,26]", max_minutes=1e-6)
    assert not cfg.train.budget_schedule
    fit(cfg, tmp_path / "cut", progress=False, log=lambda s: None, **data)
    state = load_checkpoint(tmp_path / "cut" / "checkpoints" / "last.pt")
    assert state["optimizer"]["param_groups"][0]["lr"] == pytest.approx(1e-3)


def test_fit_inside_its_budget_is_the_run_without_one(tmp_path):
    data = dict(train_dataset=FakeScenes(4, seed=1), val_dataset=FakeScenes(2, seed=2))
    plain = tiny_config(lr_milestones="[1]", lr_gamma=0.5, val_every=5)
    budgeted = tiny_config(
        lr_milestones="[1]", lr_gamma=0.5, val_every=5, max_minutes=60, budget_schedule=True
    )
    one = fit(plain, tmp_path / "one", progress=False, log=lambda s: None, **data)
    two = fit(budgeted, tmp_path / "two", progress=False, log=lambda s: None, **data)
    assert two["stopped"] == "epochs"
    rates = [r["lr"] for r in two["history"]]
    assert rates == [r["lr"] for r in one["history"]] == pytest.approx([1e-3, 5e-4])
    assert torch.equal(_weights(one["model"]), _weights(two["model"]))
