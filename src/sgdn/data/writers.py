"""Write any sgdn dataset to disk as ``sgdn``, ``cornell`` or ``jacquard`` folders.

* ``sgdn``: ``<id>r.png``, ``<id>Label.txt`` (the authors' format), ``<id>Rectangles.txt``,
  ``<id>d.tiff``, ``<id>mask.png`` and ``objects.txt`` (see :mod:`sgdn.data.sgdn_format`).
* ``cornell``: numbered folders ``01``, ``02``, ... with ``pcdXXXXr.png``, ``pcdXXXXd.tiff``
  (float32 metres), ``pcdXXXXcpos.txt`` (4 ``x y`` lines per rectangle, vertex 0 -> 1 along
  the opening; directional rectangles are written once per symmetric pair) and an empty
  ``pcdXXXXcneg.txt``; ``z.txt`` gives the object ids. Scene ``k`` is ``pcd{100 + k:04d}`` in
  folder ``{1 + k // 100:02d}``. No point cloud ``pcdXXXX.txt`` is written.
* ``jacquard``: one folder per object, ``<k>_<hash>_RGB.png``, ``_perfect_depth.tiff``,
  ``_stereo_depth.tiff`` (the same map), ``_mask.png`` (object = 255) and ``_grasps.txt``
  (``x;y;theta;opening;jaws``, CRLF, theta in Jacquard's mirrored degrees in ``(-90, 90]``,
  the range of the real files).

The output folder must be new or empty: stale scenes from an earlier write would be read back
with the new ones (and Jacquard scene numbers would continue after them).

Every folder also gets ``synth.json`` naming its format (``open_dataset("synth:DIR")``).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
from dataclasses import asdict
from pathlib import Path

import numpy as np

from sgdn.data.synth import SynthConfig, SynthDataset
from sgdn.geometry import GraspRectangle, circular_difference
from sgdn.io import (
    atomic_write,
    atomic_write_json,
    atomic_write_text,
    current_umask,
    new_partial_folder,
)

WRITE_FORMATS = ("sgdn", "cornell", "jacquard")


def _write_png(path: Path, array: np.ndarray) -> None:
    import cv2

    ok, data = cv2.imencode(".png", array)
    if not ok:
        raise ValueError(f"cannot encode {path}")
    atomic_write(path, lambda f: f.write(data.tobytes()))


def _write_rgb(path: Path, rgb: np.ndarray) -> None:
    _write_png(path, np.ascontiguousarray(rgb[..., ::-1]))


def _write_tiff(path: Path, depth: np.ndarray) -> None:
    import cv2

    ok, data = cv2.imencode(".tiff", np.asarray(depth, np.float32))
    if not ok:
        raise ValueError(f"cannot encode {path}")
    atomic_write(path, lambda f: f.write(data.tobytes()))


def symmetric_unique(rects: np.ndarray) -> np.ndarray:
    """One row per parallel-jaw rectangle: drop ``theta + pi`` twins of directional rows."""
    out: list[np.ndarray] = []
    for r in np.asarray(rects, np.float64).reshape(-1, 5):
        twin = any(
            np.allclose(r[[0, 1, 3, 4]], o[[0, 1, 3, 4]])
            and circular_difference(r[2], o[2], math.pi) < 1e-6
            for o in out
        )
        if not twin:
            out.append(r)
    return np.array(out).reshape(-1, 5)


def write_dataset(
    dataset,
    out_dir: str | Path,
    fmt: str = "sgdn",
    meta: dict | None = None,
    skipped: list[str] | None = None,
) -> Path:
    """Write every sample of a :class:`~sgdn.data.dataset.GraspDataset` to ``out_dir`` in ``fmt``
    (module docstring); ``meta`` goes into ``synth.json`` beside the format, the number of
    scenes and the dataset's gripper base.

    The folder appears complete or not at all: everything is written into a hidden sibling
    ``.<name>.partial-*`` that is renamed to ``out_dir`` at the end (and deleted on failure),
    so a crash never leaves a folder that loads as a smaller dataset (the hidden folder of a
    killed write is deleted by the next write to ``out_dir``). With a ``skipped`` list,
    a sample that cannot be read is left out and named there (``"<image id>: <why>"``, also
    in ``synth.json``) instead of stopping the write.
    """
    if fmt not in WRITE_FORMATS:
        raise ValueError(f"format must be one of {WRITE_FORMATS}, got {fmt!r}")
    out = Path(out_dir)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(
            f"output folder {out} is not empty: write {fmt} scenes into a new or empty folder "
            "(files already there would be read back with the new ones)"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    partial = new_partial_folder(out)
    try:
        count = _write_all(dataset, partial, fmt, meta, skipped)
        if count == 0:  # refused before the rename: no folder that looks finished
            first = f"; the first: {skipped[0]}" if skipped else ""
            raise ValueError(
                f"{out}: no sample could be written ({len(skipped or [])} skipped{first})"
            )
        if out.exists():
            out.rmdir()  # empty, checked above
        os.replace(partial, out)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    os.chmod(out, 0o777 & ~current_umask())
    return out


def _write_all(dataset, out: Path, fmt: str, meta, skipped) -> int:
    writer = {"sgdn": _write_sgdn, "cornell": _write_cornell, "jacquard": _write_jacquard}[fmt]
    objects = []
    for k in range(len(dataset)):
        try:
            sample = dataset[k]
        except (OSError, ValueError) as error:
            if skipped is None:
                raise
            skipped.append(f"{dataset.image_ids[k]}: {error}")
            continue
        written_id = writer(out, len(objects), sample)
        objects.append((written_id, sample.object_id or sample.image_id))
    if fmt == "sgdn":
        atomic_write_text(out / "objects.txt", "".join(f"{i} {o}\n" for i, o in objects))
    if fmt == "cornell":
        atomic_write_text(out / "z.txt", "".join(f"{i[3:]} {o} synthetic\n" for i, o in objects))
    info = {"format": fmt, "num": len(objects), "gripper_base_px": dataset.gripper_base_px}
    if skipped:
        info["skipped"] = list(skipped)
    info.update(meta or {})
    atomic_write_json(out / "synth.json", json.loads(json.dumps(info, default=str)))
    return len(objects)


def _write_sgdn(out: Path, k: int, sample) -> str:
    from sgdn.data.labels import label_from_rectangles, write_label_file
    from sgdn.data.sgdn_format import write_rectangles_file

    image_id = sample.image_id
    _write_rgb(out / f"{image_id}r.png", sample.image)
    label = sample.label
    if label is None:
        label = label_from_rectangles(sample.rectangles, sample.image.shape[:2], sample.directional)
    write_label_file(out / f"{image_id}Label.txt", label)
    if sample.directional:
        write_rectangles_file(out / f"{image_id}Rectangles.txt", sample.rectangles)
    if sample.depth is not None:
        _write_tiff(out / f"{image_id}d.tiff", sample.depth)
    if sample.mask is not None:
        _write_png(out / f"{image_id}mask.png", np.asarray(sample.mask).astype(np.uint16))
    return image_id


def _write_cornell(out: Path, k: int, sample) -> str:
    folder = out / f"{1 + k // 100:02d}"
    image_id = f"pcd{(1 + k // 100) * 100 + k % 100:04d}"
    _write_rgb(folder / f"{image_id}r.png", sample.image)
    if sample.depth is not None:
        _write_tiff(folder / f"{image_id}d.tiff", sample.depth)
    lines = []
    for r in symmetric_unique(sample.rectangles):
        for x, y in GraspRectangle(*r).to_cornell_corners():
            lines.append(f"{x:.3f} {y:.3f}")
    atomic_write_text(folder / f"{image_id}cpos.txt", "\n".join(lines) + ("\n" if lines else ""))
    atomic_write_text(folder / f"{image_id}cneg.txt", "")
    return image_id


def _write_jacquard(out: Path, k: int, sample) -> str:
    digest = hashlib.md5(f"{sample.object_id or sample.image_id}".encode()).hexdigest()
    folder = out / digest
    scene = len(list(folder.glob("*_RGB.png"))) if folder.exists() else 0
    stem = f"{scene}_{digest}"
    _write_rgb(folder / f"{stem}_RGB.png", sample.image)
    if sample.depth is not None:
        _write_tiff(folder / f"{stem}_perfect_depth.tiff", sample.depth)
        _write_tiff(folder / f"{stem}_stereo_depth.tiff", sample.depth)
    if sample.mask is not None:
        _write_png(
            folder / f"{stem}_mask.png", (np.asarray(sample.mask) > 0).astype(np.uint8) * 255
        )
    lines = []
    for r in symmetric_unique(sample.rectangles):
        # parallel-jaw: theta mod 180, in the real files' range (-90, 90]
        x, y, theta, opening, jaw = GraspRectangle(*r).to_jacquard()
        lines.append(f"{x:.5f};{y:.5f};{theta:.4f};{opening:.4f};{jaw:.4f}")
    atomic_write(
        folder / f"{stem}_grasps.txt",
        lambda f: f.write("".join(f"{ln}\r\n" for ln in lines).encode()),
    )
    return stem


def write_synthetic_dataset(
    out_dir: str | Path,
    num: int,
    seed: int = 0,
    fmt: str = "sgdn",
    cfg: SynthConfig | None = None,
) -> Path:
    """Write ``num`` synthetic scenes (:class:`~sgdn.data.synth.SynthDataset`) to ``out_dir`` in
    ``fmt`` (``sgdn``, ``cornell`` or ``jacquard``); ``synth.json`` records their config and
    seed."""
    dataset = SynthDataset(num, seed, cfg)
    return write_dataset(dataset, out_dir, fmt, meta={"config": asdict(dataset.cfg), "seed": seed})
