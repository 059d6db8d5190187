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
from pathlib import Path

from sgdn.commands._options import add_detect_arguments, add_model_arguments, detector_from_args

NAME = "predict"
HELP = "Detect grasps in images; write per-image JSON (grasps, 7D poses) and overlay PNGs."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_model_arguments(parser)
    parser.add_argument("inputs", nargs="*", metavar="IMAGE|DIR", help="images or folders")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--video", metavar="FILE", help="a video file: annotated MP4 + JSON lines")
    source.add_argument("--camera", type=int, metavar="INDEX", help="a camera (OpenCV index)")
    parser.add_argument(
        "--max-frames", type=int, default=None, help="stop after this many video frames"
    )
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument(
        "--overwrite", action="store_true",
        help="replace the files of an earlier run in --out (refused without it)",
    )  # fmt: skip
    parser.add_argument(
        "--depth", nargs="+", default=None, help="depth files (one per image) or one folder"
    )
    parser.add_argument("--intrinsics", default=None, help="JSON/YAML with fx, fy, cx, cy")
    parser.add_argument("--top-k", type=int, default=1, help="grasps per image (default 1)")
    parser.add_argument("--top-down", action="store_true", help="approach along the table normal")
    parser.add_argument("--device", default="auto", help="cpu, cuda, cuda:1 or auto")
    parser.add_argument("--no-overlay", action="store_true", help="skip the PNG overlays")
    add_detect_arguments(parser)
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
    from sgdn.detect.inputs import collect_images, depth_files_for, read_camera_file
    from sgdn.detect.predict import plan_outputs, predict_files

    video = args.video if args.video is not None else args.camera
    if video is not None and args.inputs:
        raise ValueError("give images, or --video / --camera, not both")
    if video is None and not args.inputs:
        raise ValueError("give images or folders to detect in, or --video FILE / --camera INDEX")
    if args.top_k < 1:
        raise ValueError(f"--top-k must be >= 1 (grasps per image), got {args.top_k}")
    if args.max_frames is not None and args.max_frames < 1:
        raise ValueError(f"--max-frames must be >= 1, got {args.max_frames}")
    if video is not None:
        return _video(args, video)
    images = plan_outputs(collect_images(args.inputs), Path(args.out), args.overwrite)
    depth_files = depth_files_for(args.depth, images)
    camera = read_camera_file(args.intrinsics) if args.intrinsics else None
    if args.depth and camera is None:
        raise ValueError("--depth needs --intrinsics FILE to compute 7D poses")
    kwargs = {}
    if args.gripper_base_m is not None:
        from sgdn.gripper import Gripper

        kwargs["gripper"] = Gripper(args.gripper_base_m, args.gripper_stroke_m)
    elif args.gripper_stroke_m is not None:
        raise ValueError("--gripper-stroke-m needs --gripper-base-m too")
    detector = detector_from_args(args, **kwargs)
    _, skipped = predict_files(
        detector, images, args.out, depth_files, camera, args.top_k, args.top_down,
        overlays=not args.no_overlay, overwrite=args.overwrite,
    )  # fmt: skip
    return 1 if skipped else 0  # finished, but not every image could be read


def _video(args: argparse.Namespace, source) -> int:
    from sgdn.detect.video import plan_video_outputs, predict_video

    plan_video_outputs(Path(args.out), args.overwrite)  # before the model loads
    detector = detector_from_args(args)
    predict_video(detector, source, args.out, args.top_k, args.max_frames, overwrite=args.overwrite)
    return 0
