"""``sgdn export``: a checkpoint as ONNX (fp32 or int8) or TorchScript (:mod:`sgdn.detect.export`)."""

from __future__ import annotations

import argparse

from sgdn.commands._options import add_float_heads_argument

NAME = "export"
HELP = (
    "Export a checkpoint to ONNX (fp32 or int8) or TorchScript (images in; confidence, angle, "
    "width out)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--checkpoint", required=True, help="checkpoint of sgdn train / demo")
    parser.add_argument("--format", choices=["onnx", "torchscript"], required=True)
    parser.add_argument("--out", required=True, help="output file (.onnx / .pt)")
    parser.add_argument("--opset", type=int, default=18, help="ONNX opset (default 18)")
    parser.add_argument(
        "--legacy-onnx", action="store_true", help="use the TorchScript-based ONNX exporter"
    )
    parser.add_argument("--no-check", action="store_true", help="skip the onnxruntime check")
    parser.add_argument(
        "--quantize", choices=["int8"], default=None,
        help="int8 static quantisation with ONNX Runtime (needs --calibration)",
    )  # fmt: skip
    parser.add_argument(
        "--calibration", metavar="SPEC", help="dataset FORMAT:PATH whose images calibrate int8"
    )
    parser.add_argument(
        "--calibration-images", type=int, default=200, help="images used to calibrate (200)"
    )
    add_float_heads_argument(parser)


def run(args: argparse.Namespace) -> int:
    from sgdn.data import open_dataset
    from sgdn.detect.export import export_checkpoint

    if args.calibration_images < 1:
        raise ValueError(f"--calibration-images must be >= 1, got {args.calibration_images}")
    calibration = open_dataset(args.calibration) if args.calibration else None
    report = export_checkpoint(
        args.checkpoint, args.format, args.out, args.opset, not args.legacy_onnx,
        not args.no_check, args.quantize, calibration, args.calibration_images, args.float_heads,
    )  # fmt: skip
    if "max_abs_difference_fp32" in report:
        print(
            f"onnxruntime check at batch 3: max |difference| {report['max_abs_difference_fp32']:.2e}"
        )
    if args.quantize:
        print(
            f"int8: calibrated on {report['calibration_images']} images of {args.calibration}; "
            f"float heads: {report['float_heads']}"
        )
    size = report["input_size"]
    print(
        f"wrote {report['path']} ({args.format}, {report['dtype']}): input images "
        f"[B, 3, {size}, {size}] float RGB in [0, 1]; outputs confidence, angle (k classes), "
        f"width (pixels / 150) at {size} x {size}"
    )
    return 0
