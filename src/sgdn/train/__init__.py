"""Training SGDN: the loop (:mod:`sgdn.train.trainer`: :func:`fit`, :func:`train_one_epoch`,
:func:`evaluate`), its data (:mod:`sgdn.train.loaders`), its run directory
(:mod:`sgdn.train.run_dir`), its learning-rate schedule and time budget
(:mod:`sgdn.train.schedule`) and a throughput benchmark (:mod:`sgdn.train.benchmark`).
Checkpoints are :mod:`sgdn.checkpoint`, shared with inference."""

from sgdn.checkpoint import load_checkpoint, load_model, save_checkpoint
from sgdn.train.trainer import evaluate, fit, train_one_epoch

__all__ = ["evaluate", "fit", "load_checkpoint", "load_model", "save_checkpoint", "train_one_epoch"]
