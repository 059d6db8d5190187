"""The range checks every config section's ``__post_init__`` uses."""

from __future__ import annotations

import math


def _check(ok: bool, message: str) -> None:
    """Raise ``ValueError(message)`` unless ``ok`` (every range check of the configs)."""
    if not ok:
        raise ValueError(message)


def _finite(value: float) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)
