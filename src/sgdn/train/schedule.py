"""The learning-rate schedule and the time budget of a training run.

``train.lr_milestones`` are epochs: at each the rate is multiplied by ``train.lr_gamma`` (the
paper halves it at 200/500/800/1000): torch's ``MultiStepLR``, stepped once an epoch. With
``train.max_minutes`` the run also has a wall-clock budget: training stops once it is spent
(checked after every step), and ``train.epochs`` may then be an upper bound that the budget
cuts, decaying at its epochs as without a budget (the demo trains "1000 epochs" for its
minutes). Passing the milestones by time instead was measured and not adopted
(docs/experiments.md). Under ``torchrun`` the ranks agree on the budget used (the largest of
their clocks), so they stop together.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch


@dataclass(frozen=True)
class TimeBudget:
    """``seconds`` of wall-clock time from ``started`` (``time.time()``)."""

    started: float
    seconds: float

    @classmethod
    def minutes(cls, minutes: float | None, started: float) -> TimeBudget | None:
        """The budget of ``train.max_minutes`` (None: no budget)."""
        return None if minutes is None else cls(started, 60.0 * minutes)

    def used(self) -> float:
        """The fraction of the budget spent so far (above 1: over it)."""
        return (time.time() - self.started) / self.seconds


def milestone_schedule(optimizer, milestones, gamma: float) -> torch.optim.lr_scheduler.LRScheduler:
    """``lr = base_lr * gamma ** n``, ``n`` the milestones (epochs) passed; step it once an epoch.

    Loads the scheduler state of checkpoints written by earlier releases too (their extra keys,
    such as ``passed_by_time``, are ignored).

    >>> optimizer = torch.optim.SGD(torch.nn.Linear(1, 1).parameters(), lr=1.0)
    >>> schedule = milestone_schedule(optimizer, [1], gamma=0.5)
    >>> optimizer.step(); schedule.step(); schedule.get_last_lr()
    [0.5]
    """
    return torch.optim.lr_scheduler.MultiStepLR(
        optimizer, sorted(int(m) for m in milestones), gamma
    )


__all__ = ["TimeBudget", "milestone_schedule"]
