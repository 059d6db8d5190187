"""Shared test helpers."""

from __future__ import annotations

import dataclasses
import struct
import zlib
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


def huge_png_header(width: int = 30000, height: int = 30000) -> bytes:
    """A PNG whose header says ``width x height`` (the pixels are not there): an image too large
    to decode, in a few bytes."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\x00" * (3 * 64 + 1))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat)
