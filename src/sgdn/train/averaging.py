"""An exponential moving average of the weights while training (``train.ema_decay``).

After every optimizer step ``average = decay * average + (1 - decay) * weights``, for the
parameters and the BatchNorm statistics alike (:class:`torch.optim.swa_utils.AveragedModel`
with ``use_buffers=True``); the first step copies the weights. With a few dozen real photos
the last weights of a run swing from step to step with the last batches seen; their average
is steadier. The average is what validation scores and what a checkpoint's ``model`` holds (so
``sgdn eval``, ``predict``, ``export`` and ``serve`` use it unchanged); the weights being
trained travel beside it for a resume (:data:`TRAIN_WEIGHTS` in the checkpoint's ``extra``).
"""

from __future__ import annotations

from torch import nn
from torch.optim.swa_utils import AveragedModel, get_ema_multi_avg_fn

from sgdn.checkpoint import unwrap_model

TRAIN_WEIGHTS = "train_weights"  # checkpoint["extra"] key: the trained (not averaged) weights
AVERAGED_STEPS = "averaged_steps"  # checkpoint["extra"] key: the steps averaged so far


class WeightAverage:
    """The moving average of ``model``'s weights with ``decay`` in (0, 1)."""

    def __init__(self, model: nn.Module, decay: float) -> None:
        if not 0 < decay < 1:
            raise ValueError(f"train.ema_decay must be in (0, 1) (or 0: off), got {decay}")
        self.trained = unwrap_model(model)
        self.averaged = AveragedModel(
            self.trained, multi_avg_fn=get_ema_multi_avg_fn(decay), use_buffers=True
        )

    @property
    def module(self) -> nn.Module:
        """The averaged network (a copy of the model's class)."""
        return self.averaged.module

    def update(self) -> None:
        """Fold the model's current weights into the average (after an optimizer step)."""
        self.averaged.update_parameters(self.trained)

    def extra_state(self) -> dict:
        """What a checkpoint needs beside the averaged weights to resume."""
        return {
            TRAIN_WEIGHTS: self.trained.state_dict(),
            AVERAGED_STEPS: int(self.averaged.n_averaged.item()),
        }

    def restore(self, averaged_weights: dict, extra: dict, where: str) -> None:
        """Load a checkpoint's averaged ``model`` and the trained weights of its ``extra``."""
        if TRAIN_WEIGHTS not in extra:
            raise ValueError(
                f"{where}: the checkpoint holds no {TRAIN_WEIGHTS!r}: it was written without "
                "train.ema_decay; resume it with train.ema_decay=0"
            )
        self.trained.load_state_dict(extra[TRAIN_WEIGHTS])
        self.module.load_state_dict(averaged_weights)
        self.averaged.n_averaged.fill_(int(extra.get(AVERAGED_STEPS, 1)))


def averaged_or_trained(model: nn.Module, average: WeightAverage | None) -> nn.Module:
    """The network to validate and save: the average when there is one."""
    return unwrap_model(model) if average is None else average.module
