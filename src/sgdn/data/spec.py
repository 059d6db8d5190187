"""Dataset specs: ``FORMAT:PATH`` strings naming a dataset on disk.

Known formats are the keys of :data:`DATASET_FORMATS`; an unknown one raises an error listing
them. Every dataset follows :class:`sgdn.data.dataset.GraspDataset` (``image_ids``, ``len()``,
``[i] -> Sample``, ``ground_truth(image_id)``, ``object_id(image_id)``, ...).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path


def _cornell(path: str, **kwargs):
    from sgdn.data.cornell import CornellDataset

    return CornellDataset(path, **kwargs)


def _jacquard(path: str, **kwargs):
    from sgdn.data.jacquard import JacquardDataset

    return JacquardDataset(path, **kwargs)


def _sgdn(path: str, **kwargs):
    from sgdn.data.sgdn_format import SGDNLabelDataset

    return SGDNLabelDataset(path, **kwargs)


def _synth(path: str, **kwargs):
    """``synth:N[:SEED[:SIZE]]`` (in-memory scenes) or ``synth:DIR`` (a folder ``sgdn synth``
    wrote, in whichever format its ``synth.json`` names)."""
    if Path(path).is_dir():
        return _open_written_synth(path, **kwargs)
    from sgdn.data.synth import open_synth_spec

    return open_synth_spec(path, **kwargs)


DATASET_FORMATS: dict[str, Callable] = {
    "cornell": _cornell,
    "jacquard": _jacquard,
    "sgdn": _sgdn,
    "synth": _synth,
}


def _open_written_synth(path: str | Path, **kwargs):
    """Open a folder :func:`sgdn.data.writers.write_dataset` wrote, in the format its
    ``synth.json`` names, with the gripper base it records."""
    info_path = Path(path) / "synth.json"
    if not info_path.exists():
        raise FileNotFoundError(
            f"{path} has no synth.json: open it as sgdn:, cornell: or jacquard: instead, or "
            "use synth:N[:SEED[:SIZE]] for in-memory scenes"
        )
    from sgdn.data.writers import WRITE_FORMATS

    info = json.loads(info_path.read_text())
    fmt = info.get("format")
    if fmt not in WRITE_FORMATS:
        raise ValueError(f"{info_path}: unknown format {fmt!r}; expected one of {WRITE_FORMATS}")
    dataset = DATASET_FORMATS[fmt](str(path), **kwargs)
    if info.get("gripper_base_px") is not None:
        dataset.gripper_base_px = float(info["gripper_base_px"])
    return dataset


def parse_spec(spec: str) -> tuple[str, str]:
    """Split ``"format:path"`` into ``(format, path)``; raise a clear error otherwise."""
    fmt, sep, path = spec.partition(":")
    if not sep or not path:
        raise ValueError(
            f"dataset spec {spec!r} must look like FORMAT:PATH, with FORMAT one of "
            f"{sorted(DATASET_FORMATS)} (e.g. cornell:/data/cornell)"
        )
    if fmt not in DATASET_FORMATS:
        raise ValueError(
            f"unknown dataset format {fmt!r} in {spec!r}; known: {sorted(DATASET_FORMATS)}"
        )
    return fmt, path


def open_dataset(spec: str, **kwargs):
    """Open the dataset a ``FORMAT:PATH`` spec names."""
    fmt, path = parse_spec(spec)
    return DATASET_FORMATS[fmt](path, **kwargs)
