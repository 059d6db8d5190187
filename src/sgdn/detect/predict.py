"""Grasps for a user's own image files, written as JSON and overlay pictures (``sgdn predict``).

For every image it writes ``OUT/<name>.json`` (grasps in original pixels, best first, with
scores, every likely direction per grasp, and 7D poses when depth and intrinsics are given)
and ``OUT/<name>_overlay.png`` (triangles: single-finger apex red, two-finger base blue, the
best one outlined in yellow; confidence / angle / width maps beside it), plus
``OUT/predictions.json`` with all grasps in the PRED.json format (``sgdn eval-predictions``),
each image named by its loader's id (:func:`sgdn.data.spec.image_id_of_file`: ``pcd0100`` for
Cornell's ``pcd0100r.png``), so the file scores against the dataset it came from.

An image (or depth map) that cannot be read is skipped, named and counted; the others are
written all the same.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from sgdn.data.spec import image_id_of_file
from sgdn.detect.detector import Detection, GraspDetector
from sgdn.detect.inputs import load_rgb, read_depth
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
) -> tuple[dict[str, list[TriangleGrasp]], dict[str, str]]:
    """Detect grasps in every image file and write the outputs of the module docstring.

    ``depth_files`` (one per image, or None) need ``camera`` (:func:`sgdn.detect.inputs.
    read_camera_file`) for 7D poses. Returns ``({image id: grasps}, {file: why it was
    skipped})``; ``predictions.json`` holds the first.
    """
    from sgdn.detect.drawing import overlay_panel, save_png
    from sgdn.io import atomic_write_json
    from sgdn.predictions import write_predictions

    depth_files = list(depth_files) if depth_files is not None else [None] * len(images)
    if any(d is not None for d in depth_files) and camera is None:
        raise ValueError("depth maps need the camera intrinsics to compute 7D poses")
    out = Path(out)
    predictions, skipped = {}, {}
    for image_path, depth_path in zip(images, depth_files, strict=True):
        try:
            rgb = load_rgb(image_path)
            result = _detect_one(detector, rgb, depth_path, camera, top_k, top_down, overlays)
        except (OSError, ValueError) as error:  # unreadable image or depth: skip, name, count
            skipped[str(image_path)] = str(error)
            log(f"{image_path.name}: skipped ({error})")
            continue
        image_id = image_id_of_file(image_path)
        record = {"image": str(image_path), "id": image_id, **result.as_dict()}
        atomic_write_json(out / f"{image_path.stem}.json", record)
        if overlays:
            zoom = float(max(1, round(256 / rgb.shape[0])))  # enlarge small images
            panel = overlay_panel(rgb, result.grasps, result.maps, zoom=zoom)
            save_png(out / f"{image_path.stem}_overlay.png", panel)
        predictions[image_id] = result.grasps
        log(f"{image_path.name}: {len(result.grasps)} grasp(s); best {describe(result.best)}")
    write_predictions(out / "predictions.json", predictions)
    log(f"wrote {len(predictions)} result(s) to {out}")
    if skipped:
        log(f"skipped {len(skipped)} of {len(images)} image(s) that could not be read")
    return predictions, skipped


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
