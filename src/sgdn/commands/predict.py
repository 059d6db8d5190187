"""``sgdn predict``: grasps for your own images, as JSON and overlay pictures
(:mod:`sgdn.detect.predict`).

Depth files (``--depth``, one per image in the same order, or a folder searched for
``<name>.npy`` / ``<name>.tiff`` / ``<name>.tif`` / ``<name>.png``): ``.npy``/``.tif(f)``
float metres; 16-bit ``.png`` millimetres. ``--intrinsics FILE`` is JSON or YAML with
``fx, fy, cx, cy`` (or ``K``: a 3x3 matrix), optionally ``camera_to_world`` (4x4) and
``depth_is_range`` (true for Euclidean range maps).
"""

from __future__ import annotations

import argparse

NAME = "predict"
HELP = "Detect grasps in images; write per-image JSON (grasps, 7D poses) and overlay PNGs."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="checkpoint of sgdn train / demo")
    source.add_argument(
        "--model", metavar="NAME", help="a model shipped with sgdn (e.g. tabletop-small)"
    )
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
    parser.add_argument(
        "--gripper-base-m", type=float, default=None,
        help="the gripper's base d in metres: with depth, grasps take it instead of the "
        "model's pixels",
    )  # fmt: skip
    parser.add_argument(
        "--gripper-stroke-m", type=float, default=None,
        help="the gripper's widest opening in metres: wider grasps get no pose",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from sgdn.detect.detector import GraspDetector
    from sgdn.detect.inputs import collect_images, depth_files_for, read_camera_file
    from sgdn.detect.predict import predict_files

    images = collect_images(args.inputs)
    depth_files = depth_files_for(args.depth, images)
    camera = read_camera_file(args.intrinsics) if args.intrinsics else None
    if args.depth and camera is None:
        raise ValueError("--depth needs --intrinsics FILE to compute 7D poses")
    kwargs = {} if args.threshold is None else {"confidence_threshold": args.threshold}
    if args.gripper_base_m is not None:
        from sgdn.pose import GripperSize

        kwargs["gripper"] = GripperSize(args.gripper_base_m, args.gripper_stroke_m)
    elif args.gripper_stroke_m is not None:
        raise ValueError("--gripper-stroke-m needs --gripper-base-m too")
    if args.model:
        detector = GraspDetector.from_pretrained(args.model, device=args.device, **kwargs)
    else:
        detector = GraspDetector.from_checkpoint(args.checkpoint, device=args.device, **kwargs)
    _, skipped = predict_files(
        detector, images, args.out, depth_files, camera, args.top_k, args.top_down,
        overlays=not args.no_overlay,
    )  # fmt: skip
    return 1 if skipped else 0  # finished, but not every image could be read
