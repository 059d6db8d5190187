"""``sgdn predict``: grasps for your own images, as JSON and overlay pictures.

For every image it writes ``OUT/<name>.json`` (grasps in original pixels, best first, with
scores, every likely direction per grasp, and 7D poses when depth and intrinsics are given)
and ``OUT/<name>_overlay.png`` (triangles: single-finger apex red, two-finger base blue, the
best one outlined in yellow; confidence / angle / width maps beside it), plus
``OUT/predictions.json`` with all grasps in the PRED.json format (``sgdn eval-predictions``).

Depth files (``--depth``, one per image in the same order, or a folder searched for
``<name>.npy`` / ``<name>.tiff`` / ``<name>.tif`` / ``<name>.png``): ``.npy``/``.tif(f)``
float metres; 16-bit ``.png`` millimetres. ``--intrinsics FILE`` is JSON or YAML with
``fx, fy, cx, cy`` (or ``K``: a 3x3 matrix), optionally ``camera_to_world`` (4x4) and
``depth_is_range`` (true for Euclidean range maps).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

NAME = "predict"
HELP = "Detect grasps in images; write per-image JSON (grasps, 7D poses) and overlay PNGs."

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
DEPTH_SUFFIXES = (".npy", ".tiff", ".tif", ".png")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, help="checkpoint of sgdn train / demo")
    parser.add_argument("inputs", nargs="+", metavar="IMAGE|DIR", help="images or folders")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument(
        "--depth", nargs="+", default=None, help="depth files (one per image) or one folder"
    )
    parser.add_argument("--intrinsics", default=None, help="JSON/YAML with fx, fy, cx, cy")
    parser.add_argument("--top-k", type=int, default=1, help="grasps per image (default 1)")
    parser.add_argument("--threshold", type=float, default=None, help="grasp probability")
    parser.add_argument("--top-down", action="store_true", help="approach along the table normal")
    parser.add_argument("--device", default="auto", help="cpu, cuda, cuda:1 or auto")
    parser.add_argument("--no-overlay", action="store_true", help="skip the PNG overlays")


def collect_images(inputs: list[str]) -> list[Path]:
    """Image files from files and folders (folders: ``*.png *.jpg *.jpeg *.bmp``, sorted)."""
    images: list[Path] = []
    for item in inputs:
        path = Path(item)
        if path.is_dir():
            found = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not found:
                raise ValueError(f"{path}: no images ({', '.join(IMAGE_SUFFIXES)}) in this folder")
            images.extend(found)
        elif path.is_file():
            images.append(path)
        else:
            raise FileNotFoundError(f"{path}: no such image file or folder")
    stems = [p.stem for p in images]
    duplicates = sorted({s for s in stems if stems.count(s) > 1})
    if duplicates:
        raise ValueError(f"several inputs share the output name(s) {duplicates}; rename them")
    return images


def read_depth(path: str | Path) -> np.ndarray:
    """A depth map in metres from ``.npy``, float ``.tif(f)`` (metres) or 16-bit ``.png`` (mm)."""
    import cv2

    path = Path(path)
    if path.suffix.lower() == ".npy":
        depth = np.load(path)
    else:
        depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if depth is None:
            raise ValueError(f"{path}: not a depth image OpenCV can read")
        if depth.dtype == np.uint16:
            depth = depth.astype(np.float32) / 1000.0
    depth = np.asarray(depth, np.float32)
    if depth.ndim != 2:
        raise ValueError(f"{path}: expected a single-channel [H, W] depth map, got {depth.shape}")
    return depth


def _depth_files(depth: list[str] | None, images: list[Path]) -> list[Path | None]:
    if depth is None:
        return [None] * len(images)
    if len(depth) == 1 and Path(depth[0]).is_dir():
        folder = Path(depth[0])
        out: list[Path | None] = []
        for image in images:
            found = [folder / f"{image.stem}{s}" for s in DEPTH_SUFFIXES]
            found = [p for p in found if p.is_file() and p != image]
            if not found:
                raise FileNotFoundError(
                    f"no depth for {image.name} in {folder} (looked for {image.stem}"
                    f"{{{','.join(DEPTH_SUFFIXES)}}})"
                )
            out.append(found[0])
        return out
    if len(depth) != len(images):
        raise ValueError(f"--depth got {len(depth)} files for {len(images)} images")
    return [Path(d) for d in depth]


def read_intrinsics(path: str | Path) -> dict:
    """``{"intrinsics": (fx, fy, cx, cy), "camera_to_world": 4x4 | None, "depth_is_range"}``."""
    import yaml

    from sgdn.detect.detector import parse_intrinsics

    path = Path(path)
    data = yaml.safe_load(path.read_text())
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping with fx, fy, cx, cy (or K)")
    try:
        intrinsics = parse_intrinsics(data["K"] if "K" in data else data)
    except ValueError as error:
        raise ValueError(f"{path}: {error}") from None
    transform = data.get("camera_to_world")
    if transform is not None:
        transform = np.asarray(transform, np.float64)
        if transform.shape != (4, 4):
            raise ValueError(f"{path}: camera_to_world must be 4x4, got {transform.shape}")
    return {
        "intrinsics": intrinsics,
        "camera_to_world": transform,
        "depth_is_range": bool(data.get("depth_is_range", False)),
    }


def run(args: argparse.Namespace) -> int:
    from sgdn.detect.detector import GraspDetector, load_rgb
    from sgdn.detect.drawing import overlay_panel, save_png
    from sgdn.io import atomic_write_json
    from sgdn.predictions import write_predictions

    images = collect_images(args.inputs)
    depth_files = _depth_files(args.depth, images)
    camera = read_intrinsics(args.intrinsics) if args.intrinsics else None
    if args.depth and camera is None:
        raise ValueError("--depth needs --intrinsics FILE to compute 7D poses")
    kwargs = {} if args.threshold is None else {"confidence_threshold": args.threshold}
    detector = GraspDetector.from_checkpoint(args.checkpoint, device=args.device, **kwargs)
    out = Path(args.out)
    predictions = {}
    for image_path, depth_path in zip(images, depth_files, strict=True):
        depth = read_depth(depth_path) if depth_path is not None else None
        if depth is not None and camera["depth_is_range"]:
            from sgdn.pose import depth_to_z

            depth = depth_to_z(depth, camera["intrinsics"], is_range=True).astype(np.float32)
        rgb = load_rgb(image_path)
        result = detector.detect(
            rgb,
            depth=depth,
            intrinsics=camera["intrinsics"] if depth is not None else None,
            top_k=args.top_k,
            camera_to_world=camera["camera_to_world"] if camera else None,
            top_down=args.top_down,
            return_maps=not args.no_overlay,
        )
        record = {"image": str(image_path), "id": image_path.stem, **result.as_dict()}
        atomic_write_json(out / f"{image_path.stem}.json", record)
        if not args.no_overlay:
            zoom = float(max(1, round(256 / rgb.shape[0])))  # enlarge small images
            panel = overlay_panel(rgb, result.grasps, result.maps, zoom=zoom)
            save_png(out / f"{image_path.stem}_overlay.png", panel)
        predictions[image_path.stem] = result.grasps
        best = result.best
        summary = (
            "no grasp"
            if best is None
            else (
                f"x={best.x:.1f} y={best.y:.1f} theta={np.degrees(best.theta):.1f}deg "
                f"width={best.width:.1f}px score={best.score:.3f}"
            )
        )
        print(f"{image_path.name}: {len(result.grasps)} grasp(s); best {summary}")
    write_predictions(out / "predictions.json", predictions)
    print(f"wrote {len(images)} result(s) to {out}")
    return 0
