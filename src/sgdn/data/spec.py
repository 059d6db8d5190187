"""Dataset specs: ``FORMAT:PATH`` strings naming a dataset on disk.

Known formats are the keys of :data:`DATASET_FORMATS`; an unknown one raises an error listing
them. Every dataset follows :class:`sgdn.data.dataset.GraspDataset` (``image_ids``, ``len()``,
``[i] -> Sample``, ``ground_truth(image_id)``, ``object_id(image_id)``, ...).

A part may end in ``@scale=S``: its objects appear at S times their size in the reference, a
640 x 480 Cornell photo (``cornell:DIR@scale=0.7`` for crops published at 0.7 of the photo's
pixels). Every sample then carries ``pixel_scale=S`` and training, validation, ``sgdn eval``
and the cache resize it by ``1 / S`` in place of ``data.augment.long_side``
(:func:`sgdn.data.crops.image_scale`), so joined sources train at one object size.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from pathlib import Path

from sgdn.io import read_text_file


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

    info = json.loads(read_text_file(info_path, "JSON"))
    fmt = info.get("format")
    if fmt not in WRITE_FORMATS:
        raise ValueError(f"{info_path}: unknown format {fmt!r}; expected one of {WRITE_FORMATS}")
    dataset = DATASET_FORMATS[fmt](str(path), **kwargs)
    if info.get("gripper_base_px") is not None:
        dataset.gripper_base_px = float(info["gripper_base_px"])
    return dataset


def image_id_of_file(path: str | Path) -> str:
    """The image id of an image file, by the rule every loader follows.

    The id is the file name without its extension and without the suffix the dataset layouts
    add to the id: ``_RGB`` (Jacquard ``<k>_<hash>_RGB.png``), and ``r`` (Cornell
    ``pcdXXXXr.png``, the sgdn layout's ``<id>r.png``) when it stands beside that id's label
    file (``<id>cpos.txt``, ``<id>Label.txt``) or the id is Cornell's ``pcd`` + 4 digits.
    Any other image keeps its name (``shoe.jpg`` -> ``shoe``).
    """
    path = Path(path)
    stem = path.stem
    if stem.endswith("_RGB") and len(stem) > 4:
        return stem[:-4]
    if stem.endswith("r") and len(stem) > 1:
        base = stem[:-1]
        beside = any(path.with_name(base + s).exists() for s in ("cpos.txt", "Label.txt"))
        if beside or re.fullmatch(r"pcd\d{4}", base):
            return base
    return stem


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


def split_specs(spec: str) -> list[str]:
    """The parts of ``A+B+...``: several dataset specs joined by ``+`` (each ``+`` followed by a
    known ``FORMAT:``), e.g. ``cornell:/data/cornell+jacquard:/data/jacquard``."""
    formats = "|".join(re.escape(f) for f in DATASET_FORMATS)
    return re.split(rf"\+(?=(?:{formats}):)", spec)


_SCALE_SUFFIX = re.compile(r"@scale=([^@+]*)$")


def split_pixel_scale(spec: str) -> tuple[str, float | None]:
    """``("cornell:DIR", 0.7)`` from ``"cornell:DIR@scale=0.7"``; ``(spec, None)`` without
    the suffix (module docstring)."""
    match = _SCALE_SUFFIX.search(spec)
    if match is None:
        return spec, None
    try:
        value = float(match.group(1))
    except ValueError:
        value = float("nan")
    if not value > 0:
        raise ValueError(
            f"dataset spec {spec!r}: @scale must be a number > 0, the size of its objects "
            f"relative to a 640 x 480 Cornell photo (e.g. @scale=0.7), got {match.group(1)!r}"
        )
    return spec[: match.start()], value


def open_dataset(spec: str, **kwargs):
    """Open the dataset a ``FORMAT:PATH[@scale=S]`` spec names; ``SPEC+SPEC+...`` joins several
    (:class:`sgdn.data.dataset.ConcatDataset`, their image ids must differ)."""
    parts = split_specs(spec)
    if len(parts) > 1:
        from sgdn.data.dataset import ConcatDataset

        return ConcatDataset([open_dataset(part, **kwargs) for part in parts])
    spec, pixel_scale = split_pixel_scale(spec)
    fmt, path = parse_spec(spec)
    dataset = DATASET_FORMATS[fmt](path, **kwargs)
    if pixel_scale is None:
        return dataset
    from sgdn.data.dataset import PixelScaled

    return PixelScaled(dataset, pixel_scale)
