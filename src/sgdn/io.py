"""Atomic file output: a crash never leaves a half-written file behind.

Every writer goes to a temporary file in the destination folder, flushes it to disk and then
renames it over the destination (``os.replace`` is atomic on POSIX and Windows).
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Call ``write(file)`` on a temporary binary file, then rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda f: f.write(text.encode("utf-8")))


def atomic_write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def atomic_torch_save(path: str | Path, obj: Any) -> Path:
    """``torch.save(obj)`` to ``path`` atomically (checkpoints)."""
    import torch

    return atomic_write(path, lambda f: torch.save(obj, f))


def read_number_lines(
    path: str | Path, num_fields: int, expected: str, sep: str | None = None
) -> list[tuple[int, list[float]]]:
    """``(line number, values)`` of every non-blank line of a text file of numbers.

    Each line must hold exactly ``num_fields`` numbers separated by ``sep`` (whitespace when
    None; surrounding whitespace and CRLF endings are ignored). Anything else raises
    ``ValueError("PATH:LINE: expected EXPECTED, got 'the line'")``. ``NaN`` parses as a number:
    callers decide what a non-finite value means.
    """
    path = Path(path)
    records = []
    for line_no, line in enumerate(path.read_text().splitlines(), start=1):
        text = line.strip()
        if not text:
            continue
        fields = text.split(sep)
        try:
            if len(fields) != num_fields:
                raise ValueError
            records.append((line_no, [float(v) for v in fields]))
        except ValueError:
            raise ValueError(f"{path}:{line_no}: expected {expected}, got {text!r}") from None
    return records
