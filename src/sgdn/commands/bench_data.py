"""``sgdn bench-data``: training samples per second per data worker (one process).

Measures :class:`sgdn.data.pipeline.GraspTargetDataset` with the training augmentation at
320 x 320 (compact targets; the k = 120 multi-hot map is built on the device, so k does not
change host work) on

* ``cornell``: Cornell-like 640 x 480 PNG scenes with rectangles, written to a temporary
  folder (decode, rectangle-to-region label, warp, targets);
* ``synth-folder``: synthetic 320 x 320 scenes written in sgdn format (decode, text label);
* ``synth-memory``: synthetic scenes generated on the fly.

``--json OUT`` writes ``samples_per_s_per_worker`` (the slowest of the file-based kinds),
``bytes_per_sample`` (host-to-device bytes of one item) and ``per_kind``.
"""

from __future__ import annotations

import argparse

NAME = "bench-data"
HELP = "Benchmark training-data samples/s per worker at 320x320 and the bytes per sample."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", dest="json_out", help="write the result as JSON here")
    parser.add_argument("--num", type=int, default=60, help="samples per kind (60)")
    parser.add_argument("--size", type=int, default=320, help="crop size (320)")
    parser.add_argument("--bins", type=int, default=120, help="angle classes k (reported)")


def _cornell_like(root, num: int):
    """Cornell-layout scenes, 640 x 480, one to three rectangles each."""
    import cv2
    import numpy as np

    from sgdn.geometry import GraspRectangle

    rng = np.random.default_rng(0)
    folder = root / "01"
    folder.mkdir(parents=True)
    for k in range(num):
        image = rng.integers(60, 200, (480, 640, 3), dtype=np.uint8)
        image = cv2.GaussianBlur(image, (0, 0), 3)
        lines = []
        for _ in range(int(rng.integers(3, 12))):
            rect = GraspRectangle(
                float(rng.uniform(250, 390)),
                float(rng.uniform(180, 300)),
                float(rng.uniform(-1.5, 1.5)),
                float(rng.uniform(30, 80)),
                float(rng.uniform(15, 30)),
            )
            lines += [f"{x:.2f} {y:.2f}" for x, y in rect.to_cornell_corners()]
        cv2.imwrite(str(folder / f"pcd{100 + k:04d}r.png"), image)
        (folder / f"pcd{100 + k:04d}cpos.txt").write_text("\n".join(lines) + "\n")
    return root


def _measure(dataset, size: int, num: int) -> tuple[float, int]:
    import time

    import torch

    from sgdn.data.pipeline import GraspTargetDataset
    from sgdn.data.transforms import AugmentConfig, build_train_transform

    torch.manual_seed(0)
    data = GraspTargetDataset(dataset, build_train_transform(AugmentConfig(crop_size=size)))
    item = data[0]
    nbytes = sum(v.numel() * v.element_size() for v in item.values())
    start = time.perf_counter()
    for i in range(num):
        data[i % len(data)]
    return num / (time.perf_counter() - start), int(nbytes)


def run(args: argparse.Namespace) -> int:
    import tempfile
    from pathlib import Path

    import torch

    from sgdn.data import open_dataset
    from sgdn.data.synth import SynthConfig, SynthDataset
    from sgdn.data.writers import write_dataset
    from sgdn.io import atomic_write_json

    torch.set_num_threads(1)
    import cv2

    cv2.setNumThreads(1)
    per_kind = {}
    with tempfile.TemporaryDirectory() as tmp:
        cornell = open_dataset(f"cornell:{_cornell_like(Path(tmp) / 'cornell', args.num)}")
        synth = SynthDataset(args.num, 0, SynthConfig(image_size=args.size))
        folder = open_dataset(f"sgdn:{write_dataset(synth, Path(tmp) / 'synth', 'sgdn')}")
        for kind, dataset in (
            ("cornell", cornell),
            ("synth-folder", folder),
            ("synth-memory", synth),
        ):
            rate, nbytes = _measure(dataset, args.size, args.num)
            per_kind[kind] = {"samples_per_s_per_worker": rate, "bytes_per_sample": nbytes}
            print(f"{kind:13s} {rate:7.1f} samples/s per worker, {nbytes / 1e6:.2f} MB per sample")
    result = {
        "samples_per_s_per_worker": min(
            per_kind[k]["samples_per_s_per_worker"] for k in ("cornell", "synth-folder")
        ),
        "bytes_per_sample": max(v["bytes_per_sample"] for v in per_kind.values()),
        "size": args.size,
        "angle_bins": args.bins,
        "per_kind": per_kind,
    }
    if args.json_out:
        atomic_write_json(args.json_out, result)
    return 0
