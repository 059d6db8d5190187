"""The files ``sgdn predict`` writes into its ``--out`` folder, and what ``--overwrite`` removes.

An image run writes ``OUT/<stem>.json`` and ``OUT/<stem>_overlay.png`` an image (named by the
image file's stem: :func:`output_names`) and ``OUT/predictions.json``; a video or camera run
``OUT/video.mp4`` and ``OUT/frames.jsonl``. Each run also writes its manifest
``OUT/.sgdn-predict.json``: before its first output, the names it is going to write (so that
an interrupted run's files are named too); once done, the files it wrote, each with its SHA-256.

A run refuses, before any work, an ``OUT`` holding a file it would write or a file of the
earlier run (:func:`check_outputs`), unless ``overwrite``; then :func:`remove_earlier_outputs`
deletes the earlier run's files before the first write, and nothing else: a file sgdn did not
write (a user's photo, a ``cam.json``) is never in a manifest; a file changed since sgdn wrote
it (its SHA-256 differs) stays; so does any name that is not one of sgdn's outputs
(:func:`is_output_name`), whatever the manifest says. A folder of a run without a manifest
(sgdn 0.1.0) has only the files this run writes replaced.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from sgdn.io import atomic_write_json, loads_json, read_text_file, sha256_of

COMBINED = "predictions.json"
VIDEO_OUTPUTS = ("video.mp4", "frames.jsonl")
MANIFEST = ".sgdn-predict.json"
MANIFEST_FORMAT = "sgdn-predict-outputs/1"


def output_names(image: Path) -> tuple[str, str]:
    """The per-image outputs' file names: ``<stem>.json`` and ``<stem>_overlay.png``."""
    return f"{image.stem}.json", f"{image.stem}_overlay.png"


def is_output_name(name: str) -> bool:
    """Whether ``name`` is a name sgdn predict writes (module docstring): a plain file name in
    ``OUT``, not hidden, ending in ``.json`` or ``_overlay.png``, or a video run's file."""
    plain = isinstance(name, str) and name == Path(name).name and not name.startswith(".")
    return plain and (name.endswith((".json", "_overlay.png")) or name in VIDEO_OUTPUTS)


def earlier_outputs(out: Path) -> list[Path]:
    """The files of the earlier run into ``out`` that are as sgdn wrote them, from its
    manifest (none without one, or with one sgdn cannot read)."""
    try:
        manifest = loads_json(read_text_file(out / MANIFEST, "JSON"))
    except (OSError, ValueError):  # missing, or not a manifest: nothing is removed by it
        return []
    files = manifest.get("files") if isinstance(manifest, dict) else None
    if not isinstance(files, dict) or manifest.get("format") != MANIFEST_FORMAT:
        return []
    found = []
    for name, digest in files.items():
        path = out / name
        if not (is_output_name(name) and path.is_file()):
            continue
        try:
            if digest is None or digest == sha256_of(path):
                found.append(path)
        except OSError:  # unreadable: not known to be sgdn's, kept
            continue
    return sorted(found)


def check_outputs(out: Path, outputs: Iterable[Path], overwrite: bool) -> list[Path]:
    """Refuse (``ValueError``: exit 2) an ``out`` holding any of ``outputs`` or a file of the
    earlier run, unless ``overwrite``; returns the earlier run's files (module docstring)."""
    earlier = earlier_outputs(out)
    existing = sorted({p for p in outputs if p.exists()} | set(earlier))
    if existing and not overwrite:
        names = ", ".join(p.name for p in existing[:3]) + (", ..." if len(existing) > 3 else "")
        raise ValueError(
            f"{out} already holds {len(existing)} file(s) this run would replace ({names}): "
            "pass --overwrite to replace them, or choose another --out"
        )
    return earlier


def remove_earlier_outputs(out: Path, log=print) -> list[Path]:
    """Delete the earlier run's files (:func:`earlier_outputs`) and its manifest; the files
    removed."""
    earlier = earlier_outputs(out)
    for path in earlier:
        path.unlink(missing_ok=True)
    (out / MANIFEST).unlink(missing_ok=True)
    if earlier:
        log(f"removed {len(earlier)} file(s) of the earlier sgdn predict run in {out}")
    return earlier


def record_outputs(out: Path, names: Iterable[str], done: bool) -> None:
    """Write the manifest: the ``names`` the run is going to write (``done`` False), or those
    it wrote, each with its SHA-256 (``done`` True)."""
    files = {name: sha256_of(out / name) if done else None for name in names}
    atomic_write_json(out / MANIFEST, {"format": MANIFEST_FORMAT, "files": files})
