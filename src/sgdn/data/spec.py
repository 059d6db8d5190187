"""Dataset specs: ``FORMAT:PATH`` strings naming a dataset on disk.

Known formats are the keys of :data:`DATASET_FORMATS`; an unknown one raises an error listing
them. Every dataset has ``image_ids``, ``len()``, ``[i] -> Sample`` and
``ground_truth(image_id) -> GroundTruth``.
"""

from __future__ import annotations

from collections.abc import Callable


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
    from pathlib import Path

    if Path(path).is_dir():
        from sgdn.data.writers import open_written_synth

        return open_written_synth(path, **kwargs)
    from sgdn.data.synth import open_synth_spec

    return open_synth_spec(path, **kwargs)


DATASET_FORMATS: dict[str, Callable] = {
    "cornell": _cornell,
    "jacquard": _jacquard,
    "sgdn": _sgdn,
    "synth": _synth,
}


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
