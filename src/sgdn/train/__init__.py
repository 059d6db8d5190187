"""Training SGDN: checkpoints, one-epoch and validation functions, and :func:`fit`."""

from sgdn.checkpoint import load_checkpoint, load_model, save_checkpoint
from sgdn.train.trainer import evaluate, fit, train_one_epoch

__all__ = ["evaluate", "fit", "load_checkpoint", "load_model", "save_checkpoint", "train_one_epoch"]
