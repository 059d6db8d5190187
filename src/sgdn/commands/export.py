"""``sgdn export``: a checkpoint as ONNX or TorchScript for deployment (see sgdn.detect.export)."""

from __future__ import annotations

import argparse

NAME = "export"
HELP = (
    "Export a checkpoint to ONNX or TorchScript (inputs images; outputs confidence, angle, width)."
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


def run(args: argparse.Namespace) -> int:
    from sgdn.checkpoint import load_model
    from sgdn.detect.export import check_onnx, export_onnx, export_torchscript
    from sgdn.io import check_writable

    check_writable(args.out)  # before the export, not after it
    model, cfg = load_model(args.checkpoint, device="cpu")
    size = cfg.model.input_size
    if args.format == "onnx":
        path = export_onnx(model, size, args.out, opset=args.opset, dynamo=not args.legacy_onnx)
        if not args.no_check:
            diff = check_onnx(path, model, size)
            print(f"onnxruntime check at batch 3: max |difference| {diff:.2e}")
    else:
        path = export_torchscript(model, size, args.out)
    print(
        f"wrote {path} ({args.format}): input images [B, 3, {size}, {size}] float RGB in [0, 1]; "
        f"outputs confidence [B, 2, {size}, {size}], angle [B, {cfg.model.num_angle_bins}, "
        f"{size}, {size}], width [B, 1, {size}, {size}] (pixels / 150)"
    )
    return 0
