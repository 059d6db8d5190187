"""Images per CPU second of a shipped model, end to end (object crop, network, decoding), for
machines too busy for wall-clock numbers: ``python benchmarks/cpu_speed.py [--model NAME]
[--data SPEC] [--json OUT]``.

Runs one torch thread on the Cornell samples of ../shared (or ``--data SPEC``; batch 8) and
reports images per second of this process's CPU time (user + system) beside the wall-clock
rate and the load; on an idle core the two rates agree, on a busy machine only the first is
comparable. ``--json OUT`` writes the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

SAMPLES = Path(__file__).resolve().parents[2] / "shared" / "data" / "cornell-samples"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", default="tabletop-small")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--data", default=f"cornell:{SAMPLES}", help="images (the Cornell samples)")
    parser.add_argument("--json", default=None, metavar="OUT", help="write the figures here")
    args = parser.parse_args()
    import torch

    from sgdn.data import open_dataset
    from sgdn.detect.detector import GraspDetector

    torch.set_num_threads(1)
    detector = GraspDetector.from_pretrained(args.model)
    dataset = open_dataset(args.data, depth=False)
    images = [dataset[i].image for i in range(len(dataset))]
    detector.detect(images[: args.batch_size])  # warm-up
    start_wall, start_cpu = time.perf_counter(), time.process_time()
    for k in range(0, len(images), args.batch_size):
        detector.detect(images[k : k + args.batch_size])
    wall, cpu = time.perf_counter() - start_wall, time.process_time() - start_cpu
    crop_start = time.process_time()
    for image in images:
        detector.preprocess([image])
    crop = time.process_time() - crop_start
    figures = {
        "model": args.model, "data": args.data, "num_images": len(images),
        "batch_size": args.batch_size, "threads": 1,
        "images_per_cpu_s": len(images) / cpu, "crop_images_per_cpu_s": len(images) / crop,
        "images_per_wall_s": len(images) / wall, "load_average": os.getloadavg()[0],
    }  # fmt: skip
    print(
        f"{args.model}: {len(images)} images, batch {args.batch_size}, 1 torch thread: "
        f"{figures['images_per_cpu_s']:.1f} images per CPU second end to end "
        f"({figures['crop_images_per_cpu_s']:.0f} per CPU second for the object crop and resize "
        f"alone), {figures['images_per_wall_s']:.1f} images/s wall clock at load "
        f"{figures['load_average']:.1f}"
    )
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(figures, handle, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
