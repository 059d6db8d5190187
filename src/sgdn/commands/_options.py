"""Flags shared by several commands (not a command): the rectangle metric's, the detection
settings' (the same names on every command that detects), the model's source."""

from __future__ import annotations

import argparse

from sgdn.config import DTYPES, OPENINGS, POINT_SCORES, TTA_MODES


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


def add_float_heads_argument(parser: argparse.ArgumentParser) -> None:
    """``--float-heads``: what of the heads an int8 model keeps float (``sgdn export``, ``bench``;
    the values of :data:`sgdn.detect.export.FLOAT_HEADS`, not imported: parsers stay light)."""
    parser.add_argument(
        "--float-heads", choices=["all", "last"], default="all",
        help="int8: keep the heads float (all, the default: closest to fp32) or only each "
        "head's last convolution (last: faster where the heads are wide, as in the paper "
        "configuration)",
    )  # fmt: skip


DETECT_FLAGS: dict[str, dict] = {
    "confidence_threshold": {
        "type": float, "metavar": "P", "aliases": ("--threshold",),
        "help": "a grasp point's score must exceed P, else no grasp",
    },
    "sigma": {
        "type": float, "metavar": "PX",
        "help": "smooth the grasp-probability map by a Gaussian of PX network-input pixels "
        "before picking grasps (0: off)",
    },
    "min_distance": {
        "type": int, "metavar": "PX", "help": "multi-grasp peaks at least PX input pixels apart",
    },
    "min_opening_px": {
        "type": float, "metavar": "PX", "aliases": ("--min-opening",),
        "help": "open every grasp at least PX network-input pixels (0: the width head's)",
    },
    "point_score": {
        "choices": POINT_SCORES,
        "help": "rank grasp points by the grasp probability (grasp) or by it times the most "
        "probable direction's probability (grasp-x-direction)",
    },
    "crop": {"choices": ("center", "object"), "help": "label-free crop of each image"},
    "opening": {
        "choices": OPENINGS,
        "help": "grasp opening: the width head's, widened where the depth shows the object "
        "wider along the closing line and then until no fingertip lands on it (fingers; no "
        "depth, no change), along the closing line only (depth), or the width head's (network)",
    },
    "candidates": {
        "type": int, "metavar": "N",
        "help": "with depth: N grasp peaks, each in every direction the network gives more than "
        "--direction-floor, those whose fingertips land on nothing above the table first (1: "
        "the most confident point alone)",
    },
    "clearance_px": {
        "type": float, "metavar": "C",
        "help": "with --candidates: how much wider than the grasp the gripper opens, a side, "
        "in pixels",
    },
    "direction_floor": {
        "type": float, "metavar": "P",
        "help": "with --candidates: a peak's directions are the classes more probable than P "
        "(0.5: the likely ones alone)",
    },
    "tta": {
        "choices": TTA_MODES,
        "help": "average the network's maps over copies of each input: mirrored (hflip, 2 "
        "passes), the four quarter turns (rot4, 4), both (d4, 8); none: one pass",
    },
    "dtype": {
        "choices": DTYPES,
        "help": "precision (auto: bf16 where the hardware computes it natively, else fp32; "
        "int8: an int8 .onnx from sgdn export --quantize int8)",
    },
}  # fmt: skip
"""The flag of every :class:`sgdn.config.DetectConfig` field: ``--`` and the name with dashes."""


def add_detect_arguments(
    parser: argparse.ArgumentParser,
    only: tuple[str, ...] | None = None,
    defaults: dict | None = None,
    extra_dtypes: dict[str, str] | None = None,
) -> None:
    """The detection flags (:data:`DETECT_FLAGS`; ``only``: some of them), each ``None`` by
    default: the model's ``detect`` value (``defaults``: another default for some);
    ``extra_dtypes``: a command's own ``--dtype`` values and what each means."""
    group = parser.add_argument_group(
        "detection", "override the model's detect settings (default: the model's detect.NAME)"
    )
    defaults = defaults or {}
    for name, spec in DETECT_FLAGS.items():
        if only is not None and name not in only:
            continue
        spec = dict(spec)
        flags = ("--" + name.replace("_", "-"), *spec.pop("aliases", ()))
        if name == "dtype" and extra_dtypes:
            spec["choices"] = (*spec["choices"], *extra_dtypes)
            spec["help"] += "; " + "; ".join(f"{k}: {v}" for k, v in extra_dtypes.items())
        default = defaults.get(name)
        if default is not None:
            spec["help"] += f" (default here: {default})"
        group.add_argument(*flags, dest=name, default=default, **spec)


def detect_overrides(args: argparse.Namespace) -> dict:
    """The :class:`~sgdn.config.DetectConfig` fields the detection flags gave (not None)."""
    chosen = {name: getattr(args, name, None) for name in DETECT_FLAGS}
    return {name: value for name, value in chosen.items() if value is not None}


def add_model_arguments(parser: argparse.ArgumentParser):
    """``--checkpoint FILE`` or ``--model NAME`` (a model shipped with sgdn): one is needed.
    Returns their mutually exclusive group (a command may add another source to it)."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="checkpoint of sgdn train / demo (.pt or .onnx)")
    source.add_argument(
        "--model",
        metavar="NAME",
        help="a model shipped with sgdn (sgdn.pretrained: tabletop-small)",
    )
    return source


def detector_from_args(args: argparse.Namespace, **options):
    """The :class:`~sgdn.detect.detector.GraspDetector` that ``--checkpoint`` / ``--model``
    name, on ``args.device``, with the detection flags' overrides (``options`` as
    :meth:`~sgdn.detect.detector.GraspDetector.from_config`'s win over them)."""
    from sgdn.detect.detector import GraspDetector

    options = {**detect_overrides(args), **options}
    return GraspDetector.from_checkpoint(checkpoint_path(args), device=args.device, **options)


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
