"""Images per CPU second of a shipped model, end to end (object crop, network, decoding), for
machines too busy for wall-clock numbers: ``python benchmarks/cpu_speed.py [--model NAME]``.

Runs one torch thread on the Cornell samples of ../shared (batch 8) and reports images per
second of this process's CPU time (user + system) beside the wall-clock rate and the load; on
an idle core the two rates agree, on a busy machine only the first is comparable.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

SAMPLES = Path(__file__).resolve().parents[2] / "shared" / "data" / "cornell-samples"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--model", default="tabletop-small")
    parser.add_argument("--batch-size", type=int, default=8)
    args = parser.parse_args()
    import torch

    from sgdn.data import open_dataset
    from sgdn.detect.detector import GraspDetector

    torch.set_num_threads(1)
    detector = GraspDetector.from_pretrained(args.model)
    dataset = open_dataset(f"cornell:{SAMPLES}", depth=False)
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
    print(
        f"{args.model}: {len(images)} Cornell photos, batch {args.batch_size}, 1 torch thread: "
        f"{len(images) / cpu:.1f} images per CPU second end to end ({len(images) / crop:.0f} "
        f"per CPU second for the object crop and resize alone), {len(images) / wall:.1f} "
        f"images/s wall clock at load {os.getloadavg()[0]:.1f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
