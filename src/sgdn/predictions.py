"""Prediction files: the PRED.json format any model can write and ``sgdn eval-predictions`` reads.

Format (grasps in the image's original pixel coordinates; see :mod:`sgdn.geometry`)::

    {"images": [{"id": "pcd0100",
                 "grasps": [{"x": 320.5, "y": 240.0, "theta": 1.57, "width": 60.0, "score": 0.93}]}]}

``x`` = column, ``y`` = row, ``theta`` radians counter-clockwise on screen towards the apex
(single-finger side), ``width`` = opening in pixels, ``score`` optional (higher is better).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

from sgdn.geometry import TriangleGrasp
from sgdn.io import atomic_write_json, loads_json


def read_predictions(path: str | Path) -> tuple[dict[str, list[TriangleGrasp]], int]:
    """Read PRED.json into ``{image_id: [TriangleGrasp, ...]}``; returns (predictions, dropped).

    Grasps with non-finite values (``NaN``, ``Infinity``) are dropped, counted and reported with
    a warning. Anything else not in the documented form raises ``ValueError`` naming the file
    and the entry: a value that is not a number (a string such as ``"12.0"``, a boolean), a
    missing field, an image id given twice.
    """
    path = Path(path)
    try:
        data = loads_json(path.read_bytes())
    except ValueError as error:
        raise ValueError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(data, dict) or not isinstance(data.get("images"), list):
        raise ValueError(f'{path}: expected {{"images": [{{"id": ..., "grasps": [...]}}]}}')
    predictions: dict[str, list[TriangleGrasp]] = {}
    first_seen: dict[str, int] = {}
    dropped = 0
    for index, entry in enumerate(data["images"]):
        if (
            not isinstance(entry, dict)
            or not isinstance(entry.get("id"), str | int)
            or isinstance(entry.get("id"), bool)
            or not isinstance(entry.get("grasps"), list)
        ):
            raise ValueError(f'{path}: images[{index}] must be {{"id": str, "grasps": [...]}}')
        image_id = str(entry["id"])
        if image_id in first_seen:
            raise ValueError(
                f"{path}: images[{index}] repeats the id {image_id!r} of "
                f"images[{first_seen[image_id]}]; give each image one entry"
            )
        first_seen[image_id] = index
        grasps = predictions[image_id] = []
        for g_index, record in enumerate(entry["grasps"]):
            grasp = _read_grasp(record, f"{path}: images[{index}].grasps[{g_index}]")
            if grasp is None:
                dropped += 1
            else:
                grasps.append(grasp)
    if dropped:
        warnings.warn(f"{path}: dropped {dropped} grasps with non-finite values", stacklevel=2)
    return predictions, dropped


def _read_grasp(record, where: str) -> TriangleGrasp | None:
    """One grasp record; None when a value is a non-finite number (dropped and counted)."""
    if not isinstance(record, dict):
        raise ValueError(f"{where}: expected an object with x, y, theta, width")
    missing = [k for k in ("x", "y", "theta", "width") if k not in record]
    if missing:
        raise ValueError(f"{where}: needs x, y, theta and width, got {sorted(record)}")
    optional = [k for k in ("score", "base") if record.get(k) is not None]
    fields = ["x", "y", "theta", "width", *optional]
    for key in fields:
        value = record[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            kind = "the string" if isinstance(value, str) else f"a {type(value).__name__}"
            raise ValueError(f"{where}: {key} must be a number, got {kind} {value!r}")
    if not all(math.isfinite(record[k]) for k in fields):
        return None
    try:
        return TriangleGrasp.from_dict(record)
    except ValueError as error:
        raise ValueError(f"{where}: {error}") from None


def write_predictions(path: str | Path, predictions: Mapping[str, Sequence[TriangleGrasp]]) -> Path:
    """Write ``{image_id: grasps}`` as PRED.json, atomically."""
    images = [
        {"id": image_id, "grasps": [g.as_dict() for g in grasps]}
        for image_id, grasps in predictions.items()
    ]
    return atomic_write_json(path, {"images": images})
