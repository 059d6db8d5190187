"""``sgdn bench``: warm-up, then p50/p95 latency and images/s, network alone and end to end."""

from __future__ import annotations

import argparse
from pathlib import Path

from sgdn.commands._options import (
    add_detect_arguments,
    add_float_heads_argument,
    add_model_arguments,
    checkpoint_path,
    detect_overrides,
)

NAME = "bench"
HELP = (
    "Benchmark a checkpoint, a shipped model or a config: latency, images/s (network and end to "
    "end), memory."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = add_model_arguments(parser)
    source.add_argument("--config", help="experiment YAML: random weights of its model")
    parser.add_argument("--device", default="cpu", help="cpu, cuda, cuda:1 (default cpu)")
    parser.add_argument("--batch-sizes", default="1,8,32", help="comma separated (default 1,8,32)")
    parser.add_argument(
        "--calibration", metavar="SPEC", help="dataset whose images calibrate an int8 model"
    )
    add_float_heads_argument(parser)
    parser.add_argument(
        "--channels-last", action="store_true", default=None, help="channels-last memory format"
    )
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument(
        "--compile", action="store_true",
        help="torch.compile the network (the first call's time is reported separately)",
    )  # fmt: skip
    every = "every precision this device supports, side by side (int8 needs --calibration, or "
    add_detect_arguments(parser, extra_dtypes={"all": every + "an int8 .onnx checkpoint)"})
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--image-size", default="480x640", help="end-to-end image HxW")
    parser.add_argument("--top-k", type=int, default=120, help="peaks for the multi-grasp timing")
    parser.add_argument("--json", dest="json_out", help="write the results as JSON to this file")
    parser.add_argument(
        "overrides", nargs="*", metavar="section.field=value",
        help="with --config: config overrides (e.g. model.input_size=224)",
    )  # fmt: skip


def _ints(text: str, sep: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(sep)]
    except ValueError:
        raise ValueError(f"{what} must be integers separated by {sep!r}, got {text!r}") from None
    if not values or min(values) < 1:
        raise ValueError(f"{what} must be positive integers, got {text!r}")
    return values


def _check_batch_pixels(height: int, width: int, batch: int) -> None:
    """Refuse, before any allocation, a largest batch of images over the pixel limit of one
    image the service takes (:data:`sgdn.detect.inputs.MAX_IMAGE_PIXELS`)."""
    from sgdn.detect.inputs import MAX_IMAGE_PIXELS

    if height * width * batch > MAX_IMAGE_PIXELS:
        raise ValueError(
            f"--image-size {height}x{width} at batch {batch} is {height * width * batch:,} "
            f"pixels, over the limit of {MAX_IMAGE_PIXELS:,}: give a smaller --image-size or "
            "--batch-sizes"
        )


def make_detectors(args: argparse.Namespace, tmp: str) -> dict:
    """``{dtype: GraspDetector}`` for ``--dtype`` (every supported one for ``all``)."""
    import torch

    from sgdn.detect.detector import GraspDetector
    from sgdn.runtime import cpu_capabilities

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {args.device}: no CUDA device is available here")
    if args.overrides and not args.config:
        raise ValueError("config overrides go with --config (a checkpoint carries its config)")
    # --config: its random weights, saved once, so every precision runs the same weights
    checkpoint = checkpoint_path(args) or _random_checkpoint(args, Path(tmp) / "random.pt")

    def build(dtype):
        precision = {} if dtype is None else {"dtype": dtype}
        return GraspDetector.from_checkpoint(
            checkpoint, device=args.device, channels_last=args.channels_last,
            compile=args.compile, **_settings(args), **precision,
        )  # fmt: skip

    if args.dtype != "all":
        if args.dtype == "int8" and not str(checkpoint).endswith(".onnx"):
            return {"int8": _int8_detector(args, checkpoint, tmp)}
        return {args.dtype: build(args.dtype)}
    if str(checkpoint).endswith(".onnx"):
        return {"file": build("auto")}
    gpu = args.device.startswith("cuda")
    native_bf16 = torch.cuda.is_bf16_supported() if gpu else cpu_capabilities()["native_bf16"]
    detectors = {"fp32": build("fp32")}
    if native_bf16:
        detectors["bf16"] = build("bf16")
    if not gpu and args.calibration:
        detectors["int8"] = _int8_detector(args, checkpoint, tmp)
    elif not gpu:
        print("int8: skipped (give --calibration SPEC to quantise, or an int8 .onnx checkpoint)")
    return detectors


def _int8_detector(args: argparse.Namespace, checkpoint, tmp: str):
    from sgdn.data import open_dataset
    from sgdn.detect.detector import GraspDetector
    from sgdn.detect.export import export_checkpoint

    if not args.calibration:
        raise ValueError("--dtype int8 needs --calibration SPEC (the images that calibrate it)")
    path = Path(tmp) / "int8.onnx"
    calibration = open_dataset(args.calibration)
    export_checkpoint(
        checkpoint, "onnx", path, check=False, quantize="int8", calibration=calibration,
        float_heads=args.float_heads,
    )  # fmt: skip
    return GraspDetector.from_checkpoint(path, **_settings(args))


def _settings(args: argparse.Namespace) -> dict:
    """The detection flags as detector overrides, but the precision (one per detector)."""
    return {k: v for k, v in detect_overrides(args).items() if k != "dtype"}


def _random_checkpoint(args: argparse.Namespace, path):
    """``--config``'s model (with ``args.overrides``) and random weights as a checkpoint: the
    weights every precision of a ``--config`` run shares (speed only)."""
    from sgdn.checkpoint import save_checkpoint
    from sgdn.config import load_config
    from sgdn.model import build_model

    cfg = load_config(args.config, [*args.overrides, "model.pretrained=null"])
    return save_checkpoint(path, build_model(cfg.model), None, None, 0, cfg)


def run(args: argparse.Namespace) -> int:
    import tempfile

    import torch

    from sgdn.detect.bench import benchmark, describe_environment, environment, format_results
    from sgdn.io import atomic_write_json, check_writable

    if args.threads:
        torch.set_num_threads(args.threads)
    batch_sizes = _ints(args.batch_sizes, ",", "--batch-sizes")
    size = _ints(args.image_size.lower(), "x", "--image-size")
    if len(size) != 2:
        raise ValueError(
            f"--image-size must be HEIGHTxWIDTH, e.g. 480x640, got {args.image_size!r}"
        )
    height, width = size
    _check_batch_pixels(height, width, max(batch_sizes))
    if args.iterations < 1 or args.warmup < 0:
        raise ValueError("--iterations must be >= 1 and --warmup >= 0")
    if args.json_out:
        check_writable(args.json_out)  # before the work, not after it
    with tempfile.TemporaryDirectory() as tmp:
        detectors = make_detectors(args, tmp)
        env = environment(next(iter(detectors.values())))
        print(describe_environment(env))
        tta = next(iter(detectors.values())).tta
        if tta != "none":
            print(f"test-time averaging: {tta} (every image's copies in the network's time)")
        results = []
        for detector in detectors.values():
            rows = benchmark(
                detector, batch_sizes, (height, width), args.warmup, args.iterations, args.top_k
            )
            built_int8 = detector.dtype == "int8" and args.calibration  # quantised here
            extra = {"float_heads": args.float_heads} if built_int8 else {}
            results += [
                {
                    **row,
                    "dtype": detector.dtype,
                    "backend": detector.backend,
                    "tta": detector.tta,
                    "point_score": detector.decoder.point_score,
                    **extra,
                }
                for row in rows
            ]
    print(format_results(results))
    if args.json_out:
        atomic_write_json(args.json_out, {**env, "image_size": [height, width], "results": results})
    return 0
