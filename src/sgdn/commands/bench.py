"""``sgdn bench``: warm-up, then p50/p95 latency and images/s, network alone and end to end."""

from __future__ import annotations

import argparse

NAME = "bench"
HELP = "Benchmark a checkpoint or a config: latency, images/s (network and end to end), memory."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--checkpoint", help="checkpoint of sgdn train / demo")
    source.add_argument("--config", help="experiment YAML: random weights of its model")
    parser.add_argument("--device", default="cpu", help="cpu, cuda, cuda:1 (default cpu)")
    parser.add_argument("--batch-sizes", default="1,8,32", help="comma separated (default 1,8,32)")
    parser.add_argument("--dtype", choices=["fp32", "bf16", "fp16"], default="fp32")
    parser.add_argument("--channels-last", action="store_true", help="channels-last memory format")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--image-size", default="480x640", help="end-to-end image HxW")
    parser.add_argument("--top-k", type=int, default=120, help="peaks for the multi-grasp timing")
    parser.add_argument("--json", dest="json_out", help="write the results as JSON to this file")


def _ints(text: str, sep: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(sep)]
    except ValueError:
        raise ValueError(f"{what} must be integers separated by {sep!r}, got {text!r}") from None
    if not values or min(values) < 1:
        raise ValueError(f"{what} must be positive integers, got {text!r}")
    return values


def make_detector(args: argparse.Namespace):
    import torch

    from sgdn.detect.detector import GraspDetector

    if args.device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"--device {args.device}: no CUDA device is available here")
    options = {"precision": args.dtype, "channels_last": args.channels_last}
    if args.checkpoint:
        return GraspDetector.from_checkpoint(args.checkpoint, device=args.device, **options)
    from sgdn.config import load_config

    return GraspDetector.from_config(load_config(args.config), device=args.device, **options)


def run(args: argparse.Namespace) -> int:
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
    if args.iterations < 1 or args.warmup < 0:
        raise ValueError("--iterations must be >= 1 and --warmup >= 0")
    if args.json_out:
        check_writable(args.json_out)  # before the work, not after it
    detector = make_detector(args)
    env = environment(detector)
    print(describe_environment(env))
    results = benchmark(
        detector, batch_sizes, (height, width), args.warmup, args.iterations, args.top_k
    )
    print(format_results(results))
    if args.json_out:
        atomic_write_json(args.json_out, {**env, "image_size": [height, width], "results": results})
    return 0
