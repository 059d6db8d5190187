"""Flags shared by several commands (not a command): the rectangle metric's, the precision."""

from __future__ import annotations

import argparse


def add_metric_arguments(parser: argparse.ArgumentParser) -> None:
    """The metric's flags, shared by every command that scores grasps."""
    parser.add_argument(
        "--angle-mode",
        choices=["symmetric", "directional"],
        default=None,
        help="compare angles mod pi (symmetric) or on the circle mod 2pi (directional); "
        "default: what the ground truth supports",
    )
    parser.add_argument(
        "--iou", choices=["exact", "raster"], default="exact", help="IoU on polygons or pixels"
    )
    parser.add_argument(
        "--jaw",
        choices=["base", "half-opening"],
        default="base",
        help="jaw size of the predicted rectangle: the triangle base d, or opening/2",
    )
    parser.add_argument(
        "--top-k", type=int, default=1, help="an image is correct if any of its top K grasps is"
    )
    parser.add_argument("--angle-threshold", type=float, default=30.0, help="degrees (default 30)")
    parser.add_argument("--iou-threshold", type=float, default=0.25, help="default 0.25")


def metric_settings_from_args(args: argparse.Namespace):
    from sgdn.metric import MetricSettings

    return MetricSettings(
        angle_threshold_deg=args.angle_threshold,
        iou_threshold=args.iou_threshold,
        angle_mode=args.angle_mode,
        iou=args.iou,
        jaw=args.jaw,
        top_k=args.top_k,
    )


def add_dtype_argument(parser: argparse.ArgumentParser, extra: tuple[str, ...] = ()) -> None:
    """``--dtype``: the inference precision (:data:`sgdn.runtime.DTYPES`)."""
    parser.add_argument(
        "--dtype", choices=["auto", "fp32", "bf16", "fp16", "int8", *extra], default="auto",
        help="precision (auto: bf16 where the hardware computes it natively, else fp32; int8: "
        "an int8 .onnx from sgdn export --quantize int8)",
    )  # fmt: skip


def add_float_heads_argument(parser: argparse.ArgumentParser) -> None:
    """``--float-heads``: what of the heads an int8 model keeps float (``sgdn export``, ``bench``;
    the values of :data:`sgdn.detect.export.FLOAT_HEADS`, not imported: parsers stay light)."""
    parser.add_argument(
        "--float-heads", choices=["all", "last"], default="all",
        help="int8: keep the heads float (all, the default: closest to fp32) or only each "
        "head's last convolution (last: faster where the heads are wide, as in the paper "
        "configuration)",
    )  # fmt: skip


def add_opening_argument(parser: argparse.ArgumentParser) -> None:
    """``--opening``: where a grasp's width comes from (the values of
    :data:`sgdn.detect.opening.OPENINGS` and its ``DEFAULT_OPENING``, not imported: parsers
    stay light; a test checks they agree)."""
    parser.add_argument(
        "--opening", choices=["fingers", "depth", "network"], default="fingers",
        help="grasp opening: the width head's, widened where the depth shows the object wider "
        "along the closing line and then until no fingertip lands on it (fingers, the default; "
        "no depth, no change), widened along the closing line only (depth), or the width "
        "head's alone (network)",
    )  # fmt: skip


def add_tta_argument(parser: argparse.ArgumentParser) -> None:
    """``--tta``: test-time averaging over turned and mirrored copies (the values of
    :data:`sgdn.detect.tta.TTA_MODES`, not imported: parsers stay light; a test checks they
    agree)."""
    parser.add_argument(
        "--tta", choices=["none", "hflip", "rot4", "d4"], default="none",
        help="average the network's maps over copies of each input: mirrored (hflip, 2 "
        "passes), the four quarter turns (rot4, 4 passes), both (d4, 8 passes); none: one pass, "
        "the default",
    )  # fmt: skip


def add_min_opening_argument(parser: argparse.ArgumentParser) -> None:
    """``--min-opening PX``: the narrowest opening a grasp is decoded with (``GraspDecoder.
    min_opening_px``; default: the model's ``train.min_opening_px``)."""
    parser.add_argument(
        "--min-opening", type=float, default=None, metavar="PX",
        help="open every grasp at least this many network-input pixels (default: the model's "
        "train.min_opening_px; 0: the width head's openings as they are)",
    )  # fmt: skip


def add_point_score_argument(parser: argparse.ArgumentParser) -> None:
    """``--point-score``: what grasp points are ranked by (:data:`sgdn.config.POINT_SCORES`;
    default: the model's ``train.point_score``)."""
    from sgdn.config import POINT_SCORES

    parser.add_argument(
        "--point-score", choices=POINT_SCORES, default=None,
        help="rank grasp points by the grasp probability (grasp) or by it times the most "
        "probable direction's probability (grasp-x-direction); default: the model's "
        "train.point_score",
    )  # fmt: skip


def add_candidate_arguments(
    parser: argparse.ArgumentParser, candidates: int = 1, clearance: bool = True
) -> None:
    """``--candidates`` (default ``candidates``), ``--clearance-px`` (with ``clearance``; ``sgdn
    sim`` takes it from its gripper), ``--direction-floor``: grasps whose fingertips are clear in
    the depth image first (:class:`sgdn.detect.detector.GraspDetector`; its defaults not
    imported: parsers stay light)."""
    parser.add_argument(
        "--candidates", type=int, default=candidates, metavar="N",
        help="with depth: N grasp peaks, each in every direction the network gives more than "
        "--direction-floor, those whose fingertips land on nothing above the table first "
        f"({candidates}; 1: the most confident point alone)",
    )  # fmt: skip
    if clearance:
        parser.add_argument(
            "--clearance-px", type=float, default=0.0, metavar="C",
            help="with --candidates: how much wider than the grasp the gripper opens, a side, "
            "in pixels (0)",
        )  # fmt: skip
    parser.add_argument(
        "--direction-floor", type=float, default=None, metavar="P",
        help="with --candidates: a peak's directions are the classes more probable than P "
        "(default: the detector's, 0.05; 0.5: the likely ones alone)",
    )  # fmt: skip


def candidate_settings(args: argparse.Namespace) -> dict:
    """The detector settings :func:`add_candidate_arguments` gave (none when not added)."""
    chosen = {k: getattr(args, k, None) for k in ("candidates", "clearance_px", "direction_floor")}
    return {k: v for k, v in chosen.items() if v is not None}


def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """``--checkpoint FILE`` or ``--model NAME`` (a model shipped with sgdn): one is needed."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="checkpoint of sgdn train / demo (.pt or .onnx)")
    source.add_argument(
        "--model",
        metavar="NAME",
        help="a model shipped with sgdn (sgdn.pretrained: tabletop-small)",
    )


def detector_from_args(args: argparse.Namespace, **overrides):
    """The :class:`~sgdn.detect.detector.GraspDetector` that ``--checkpoint`` / ``--model``
    name, on ``args.device``."""
    from sgdn.detect.detector import GraspDetector

    if getattr(args, "opening", None) is not None:
        overrides.setdefault("opening", args.opening)
    if getattr(args, "min_opening", None) is not None:
        overrides.setdefault("min_opening_px", args.min_opening)
    if getattr(args, "tta", None) is not None:
        overrides.setdefault("tta", args.tta)
    if getattr(args, "point_score", None) is not None:
        overrides.setdefault("point_score", args.point_score)
    for key, value in candidate_settings(args).items():
        overrides.setdefault(key, value)
    return GraspDetector.from_checkpoint(checkpoint_path(args), device=args.device, **overrides)


def model_source(args: argparse.Namespace) -> str:
    """What ``--checkpoint`` / ``--model`` named, for reports."""
    return f"model {args.model}" if getattr(args, "model", None) else str(args.checkpoint)


def checkpoint_path(args: argparse.Namespace) -> str | None:
    """The file that ``--checkpoint`` / ``--model`` name (a shipped model's file is checked
    against its sha256 first), or None when neither was given."""
    if getattr(args, "model", None):
        from sgdn.pretrained import model_path

        return str(model_path(args.model))
    return args.checkpoint
