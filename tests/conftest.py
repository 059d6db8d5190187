"""Shared test helpers, and the one way a test reaches the sample data beside the clone.

Real Cornell and Jacquard samples live outside the repository, in ``../shared/data/NAME`` (a
user's clone does not have them). A test gets such a folder from :func:`shared_data` or the
``cornell_samples`` / ``jacquard_samples`` fixtures only, which skip the test, saying why, when
the folder is absent: a fresh clone passes the suite. ``SGDN_SHARED=/path`` names another folder
that holds ``data/NAME`` (a missing one simulates a clone without the data).
tests/test_shared_data.py checks that no test names the folder another way.
"""

from __future__ import annotations

import dataclasses
import os
import struct
import zlib
from pathlib import Path

import pytest
import torch

SHARED_ENV = "SGDN_SHARED"
"""The environment variable naming the folder that plays ``../shared`` (it holds ``data/``)."""


def shared_root() -> Path:
    """``$SGDN_SHARED``, else ``shared/`` beside the repository (``../shared`` from its root)."""
    return Path(os.environ.get(SHARED_ENV) or Path(__file__).resolve().parents[2] / "shared")


def shared_data(name: str) -> Path:
    """The sample-data folder ``data/NAME`` of :func:`shared_root`; skips the calling test (or
    fixture) when it is absent, with the reason naming the folder and how to point elsewhere."""
    folder = shared_root() / "data" / name
    if not folder.is_dir():
        pytest.skip(f"needs the sample data {folder} (absent; {SHARED_ENV}=DIR reads DIR/data/)")
    return folder


@pytest.fixture
def cornell_samples() -> Path:
    """The Cornell sample folders (``01/pcd0100r.png`` ...): :func:`shared_data`."""
    return shared_data("cornell-samples")


@pytest.fixture
def jacquard_samples() -> Path:
    """The Jacquard sample scenes (``OBJECT/K_OBJECT_RGB.png`` ...): :func:`shared_data`."""
    return shared_data("jacquard-samples")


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


def huge_png_header(width: int = 30000, height: int = 30000) -> bytes:
    """A PNG whose header says ``width x height`` (the pixels are not there): an image too large
    to decode, in a few bytes."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        body = kind + data
        return struct.pack(">I", len(data)) + body + struct.pack(">I", zlib.crc32(body))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\x00" * (3 * 64 + 1))
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", idat)
