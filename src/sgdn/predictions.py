"""Prediction files: the PRED.json format any model can write and ``sgdn eval-predictions`` reads.

Format (grasps in the image's original pixel coordinates; see :mod:`sgdn.geometry`)::

    {"images": [{"id": "pcd0100",
                 "grasps": [{"x": 320.5, "y": 240.0, "theta": 1.57, "width": 60.0, "score": 0.93}]}]}

``x`` = column, ``y`` = row, ``theta`` radians counter-clockwise on screen towards the apex
(single-finger side), ``width`` = opening in pixels, ``score`` optional (higher is better).
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path

from sgdn.geometry import TriangleGrasp
from sgdn.io import atomic_write_json


def read_predictions(path: str | Path) -> tuple[dict[str, list[TriangleGrasp]], int]:
    """Read PRED.json into ``{image_id: [TriangleGrasp, ...]}``; returns (predictions, dropped).

    Grasps with non-finite values are dropped, counted and reported with a warning; anything
    not in the documented form raises ``ValueError`` naming the file and the entry.
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path}: not valid JSON ({error})") from None
    if not isinstance(data, dict) or not isinstance(data.get("images"), list):
        raise ValueError(f'{path}: expected {{"images": [{{"id": ..., "grasps": [...]}}]}}')
    predictions: dict[str, list[TriangleGrasp]] = {}
    dropped = 0
    for index, entry in enumerate(data["images"]):
        if (
            not isinstance(entry, dict)
            or "id" not in entry
            or not isinstance(entry.get("grasps"), list)
        ):
            raise ValueError(f'{path}: images[{index}] must be {{"id": str, "grasps": [...]}}')
        grasps = predictions.setdefault(str(entry["id"]), [])
        for g_index, record in enumerate(entry["grasps"]):
            where = f"{path}: images[{index}].grasps[{g_index}]"
            if not isinstance(record, dict):
                raise ValueError(f"{where}: expected an object with x, y, theta, width")
            values = [record.get(k) for k in ("x", "y", "theta", "width")]
            if any(v is None for v in values):
                raise ValueError(f"{where}: needs x, y, theta and width, got {sorted(record)}")
            if not all(isinstance(v, int | float) and math.isfinite(v) for v in values):
                dropped += 1
                continue
            try:
                grasps.append(TriangleGrasp.from_dict(record))
            except ValueError as error:
                raise ValueError(f"{where}: {error}") from None
    if dropped:
        warnings.warn(f"{path}: dropped {dropped} grasps with non-finite values", stacklevel=2)
    return predictions, dropped


def write_predictions(path: str | Path, predictions: Mapping[str, Sequence[TriangleGrasp]]) -> Path:
    """Write ``{image_id: grasps}`` as PRED.json, atomically."""
    images = [
        {"id": image_id, "grasps": [g.as_dict() for g in grasps]}
        for image_id, grasps in predictions.items()
    ]
    return atomic_write_json(path, {"images": images})
