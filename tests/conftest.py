"""Shared test helpers."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import torch


def write_tiny_checkpoint(path: Path, num_angle_bins: int, seed: int, size: int = 64) -> Path:
    """A resnet18 SGDN at ``size`` px with random weights (seeded), saved as a real checkpoint."""
    from sgdn.checkpoint import save_checkpoint
    from sgdn.config import ExperimentConfig, ModelConfig
    from sgdn.model import build_model

    torch.manual_seed(seed)
    cfg = ExperimentConfig(
        model=ModelConfig(backbone="resnet18", num_angle_bins=num_angle_bins, input_size=size)
    )
    cfg.data.augment = dataclasses.replace(cfg.data.augment, crop_size=size)
    return save_checkpoint(path, build_model(cfg.model), None, None, 0, cfg)


SHARED_DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
JACQUARD_SAMPLES = SHARED_DATA / "jacquard-samples"
CORNELL_SAMPLES = SHARED_DATA / "cornell-samples"
