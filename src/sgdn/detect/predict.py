"""Grasps for a user's own image files, written as JSON and overlay pictures (``sgdn predict``).

For every image it writes ``OUT/<name>.json`` (grasps in original pixels, best first, with
scores, every likely direction per grasp, and 7D poses when depth and intrinsics are given)
and ``OUT/<name>_overlay.png`` (triangles: single-finger apex red, two-finger base blue, the
best one outlined in yellow; confidence / angle / width maps beside it), plus
``OUT/predictions.json`` with all grasps in the PRED.json format (``sgdn eval-predictions``),
each image named by its loader's id (:func:`sgdn.data.spec.image_id_of_file`: ``pcd0100`` for
Cornell's ``pcd0100r.png``), so the file scores against the dataset it came from.

An image (or depth map) that cannot be read or used (an image under ``MIN_IMAGE_SIDE`` px a
side) is skipped, named and counted by reason; the others are written all the same.

Nothing is overwritten unasked (:func:`plan_outputs`, before any detection): an ``OUT`` that
holds any of these files (a user's ``cam.json`` beside ``cam.png``) or an earlier run's
(:mod:`sgdn.detect.outputs`) is refused unless ``overwrite``, since merging would mix two runs'
settings in one ``predictions.json``; with ``overwrite``, the earlier run's files are removed
before the first write, and inputs that are outputs of this run or of the earlier one (the
overlays of an earlier run into the image folder) are left out, not detected on. An image whose
own JSON would be the combined file (``predictions.png``) is refused: rename it.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sgdn.data.spec import image_id_of_file
from sgdn.detect.detector import Detection, GraspDetector
from sgdn.detect.inputs import MIN_IMAGE_SIDE, ImageTooSmall, load_rgb, read_depth
from sgdn.detect.outputs import (
    COMBINED,
    check_outputs,
    output_names,
    record_outputs,
    remove_earlier_outputs,
)
from sgdn.geometry import TriangleGrasp


def predict_files(
    detector: GraspDetector,
    images: Sequence[Path],
    out: str | Path,
    depth_files: Sequence[Path | None] | None = None,
    camera: dict | None = None,
    top_k: int = 1,
    top_down: bool = False,
    overlays: bool = True,
    log=print,
    overwrite: bool = False,
) -> tuple[dict[str, list[TriangleGrasp]], dict[str, str]]:
    """Detect grasps in every image file and write the outputs of the module docstring.

    ``depth_files`` (one per image, or None) need ``camera`` (:func:`sgdn.detect.inputs.
    read_camera_file`) for 7D poses. Returns ``({image id: grasps}, {file: why it was
    skipped})``; ``predictions.json`` holds the first. ``overwrite``: see the module docstring.
    """
    from sgdn.detect.drawing import overlay_panel, save_png
    from sgdn.io import atomic_write_json
    from sgdn.predictions import write_predictions

    depth_files = list(depth_files) if depth_files is not None else [None] * len(images)
    if any(d is not None for d in depth_files) and camera is None:
        raise ValueError("depth maps need the camera intrinsics to compute 7D poses")
    out = Path(out)
    images = plan_outputs(images, out, overwrite, log)
    if overwrite:
        remove_earlier_outputs(out, log)
    per_image = 2 if overlays else 1  # of output_names: the JSON, and the overlay
    planned = [name for image in images for name in output_names(image)[:per_image]]
    record_outputs(out, [*planned, COMBINED], done=False)
    predictions, skipped, reasons, written = {}, {}, Counter(), []
    for image_path, depth_path in zip(images, depth_files, strict=True):
        stage = "could not be read"
        try:
            rgb = load_rgb(image_path)
            stage = "had an unusable depth map" if depth_path else "failed in detection"
            result = _detect_one(detector, rgb, depth_path, camera, top_k, top_down, overlays)
        except (OSError, ValueError) as error:  # unusable image or depth: skip, name, count
            skipped[str(image_path)] = str(error)
            too_small = isinstance(error, ImageTooSmall)
            reasons[f"smaller than {MIN_IMAGE_SIDE} px a side" if too_small else stage] += 1
            log(f"{image_path.name}: skipped ({error})")
            continue
        image_id = image_id_of_file(image_path)
        record = {"image": str(image_path), "id": image_id, **result.as_dict()}
        json_name, overlay_name = output_names(image_path)
        atomic_write_json(out / json_name, record)
        written.append(json_name)
        if overlays:
            zoom = float(max(1, round(256 / rgb.shape[0])))  # enlarge small images
            panel = overlay_panel(rgb, result.grasps, result.maps, zoom=zoom)
            save_png(out / overlay_name, panel)
            written.append(overlay_name)
        predictions[image_id] = result.grasps
        log(f"{image_path.name}: {len(result.grasps)} grasp(s); best {describe(result.best)}")
    write_predictions(out / COMBINED, predictions)
    record_outputs(out, [*written, COMBINED], done=True)
    log(f"wrote {len(predictions)} result(s) to {out}")
    if skipped:
        why = ", ".join(f"{count} {reason}" for reason, count in reasons.most_common())
        log(f"skipped {len(skipped)} of {len(images)} image(s): {why}")
    return predictions, skipped


def plan_outputs(images: Sequence[Path], out: Path, overwrite: bool, log=print) -> list[Path]:
    """The images to detect on, once every output of the run is known to lose nothing (module
    docstring); raises ``ValueError`` (exit 2) before any work otherwise, and
    ``PermissionError`` when ``out`` cannot be written."""
    from sgdn.io import check_writable

    images = [Path(p) for p in images]
    for image in images:
        if output_names(image)[0] == COMBINED:
            raise ValueError(
                f"{image}: its grasps would be written to {COMBINED}, the file of all images; "
                "rename the image"
            )
    outputs = {out / COMBINED} | {out / name for image in images for name in output_names(image)}
    earlier = check_outputs(out, outputs, overwrite)
    replaced = {p.resolve() for p in outputs | set(earlier)}
    own = [p for p in images if p.resolve() in replaced]
    if own:
        log(f"left out {len(own)} image(s) in {out} that are outputs of sgdn predict")
        images = [p for p in images if p not in own]
    if not images:
        raise ValueError(
            f"no image to detect in: every input is an output of sgdn predict in {out}"
        )
    check_writable(out / COMBINED)  # before the work, not after it
    return images


def _detect_one(detector, rgb, depth_path, camera, top_k, top_down, maps) -> Detection:
    depth = read_depth(depth_path) if depth_path is not None else None
    if depth is not None and camera["depth_is_range"]:
        from sgdn.pose import depth_to_z

        depth = depth_to_z(depth, camera["intrinsics"], is_range=True).astype(np.float32)
    return detector.detect(
        rgb,
        depth=depth,
        intrinsics=camera["intrinsics"] if depth is not None else None,
        top_k=top_k,
        camera_to_world=camera["camera_to_world"] if camera else None,
        top_down=top_down,
        return_maps=maps,
    )


def describe(grasp: TriangleGrasp | None) -> str:
    """One grasp in a few words (``"no grasp"`` for None)."""
    if grasp is None:
        return "no grasp"
    return (
        f"x={grasp.x:.1f} y={grasp.y:.1f} theta={math.degrees(grasp.theta):.1f}deg "
        f"width={grasp.width:.1f}px score={grasp.score:.3f}"
    )
