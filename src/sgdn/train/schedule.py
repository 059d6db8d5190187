"""The learning-rate schedule and the time budget of a training run.

``train.lr_milestones`` are epochs: at each the rate is multiplied by ``train.lr_gamma`` (the
paper halves it at 200/500/800/1000). With ``train.max_minutes`` the run also has a wall-clock
budget; with ``train.budget_schedule`` (off by default) a milestone ``m`` of ``train.epochs`` is
passed as well once the run has used ``m / epochs`` of that budget, whichever comes first. So a
run that cannot finish its epochs in time still decays its rate in the schedule's proportions
and ends on the last rate, instead of being cut while the rate is still the first one; a run
that fits its budget decays at its epochs exactly as without one. Off by default because on the
Cornell samples a run cut at half its epochs scored lower that way than at its first rate
(README "Training"); without it, ``train.epochs`` may be an upper bound that the budget cuts
(the demo trains "1000 epochs" for its minutes, decaying at its config's epochs).

Checked after every step, so a budget of a few epochs decays inside them. Under ``torchrun``
the ranks agree on the budget used (the largest of their clocks), so they decay together.
"""

from __future__ import annotations

import bisect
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


class MilestoneLR(torch.optim.lr_scheduler.LRScheduler):
    """``lr = base_lr * gamma ** n``, ``n`` the milestones passed: by epoch (as
    :class:`torch.optim.lr_scheduler.MultiStepLR`, stepped once an epoch) or by time
    (:meth:`pass_by_time`, the fraction of the run's budget used, after every step).

    >>> model = torch.nn.Linear(1, 1)
    >>> optimizer = torch.optim.SGD(model.parameters(), lr=1.0)
    >>> schedule = MilestoneLR(optimizer, milestones=[20, 26], gamma=0.5, epochs=30)
    >>> schedule.pass_by_time(0.7)  # 70 % of the budget used: past 20/30, not 26/30
    True
    >>> optimizer.param_groups[0]["lr"]
    0.5
    """

    def __init__(self, optimizer, milestones, gamma: float, epochs: int, last_epoch: int = -1):
        self.epoch_milestones = sorted(int(m) for m in milestones)
        self.budget_fractions = [m / epochs for m in self.epoch_milestones]
        self.gamma = float(gamma)
        self.passed_by_time = 0
        super().__init__(optimizer, last_epoch)

    def passed(self) -> int:
        """The milestones passed: by the epochs done or by time, whichever are more."""
        by_epoch = bisect.bisect_right(self.epoch_milestones, self.last_epoch)
        return max(by_epoch, self.passed_by_time)

    def get_lr(self) -> list[float]:
        return [base * self.gamma ** self.passed() for base in self.base_lrs]

    def describe(self, minutes: float) -> str:
        """The schedule in words, for the log: epochs and the matching minutes of the budget."""
        if not self.epoch_milestones:
            return f"time budget {minutes:g} min; constant learning rate"
        epochs = ", ".join(map(str, self.epoch_milestones))
        times = ", ".join(f"{minutes * f:.1f}" for f in self.budget_fractions)
        return (
            f"time budget {minutes:g} min; learning rate x {self.gamma:g} after epochs {epochs} "
            f"or {times} min, whichever comes first"
        )

    def pass_by_time(self, used: float) -> bool:
        """Pass the milestones due at ``used`` (fraction of the time budget spent); True when
        the rate changed. Never raises the rate again."""
        due = bisect.bisect_right(self.budget_fractions, used)
        if due <= self.passed_by_time:
            return False
        self.passed_by_time = due
        rates = self.get_lr()
        for group, rate in zip(self.optimizer.param_groups, rates, strict=True):
            group["lr"] = rate
        self._last_lr = rates
        return True


__all__ = ["MilestoneLR", "TimeBudget"]
