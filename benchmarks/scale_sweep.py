"""How a model holds when the camera moves: top-1 accuracy with the objects at several sizes.

Scores a model (``--model NAME`` or ``--checkpoint PATH``) as it is (no training) on a data spec
(``FORMAT:PATH[@scale=S]``, :mod:`sgdn.data.spec`) with each photo shown at ``--scales``
(default 0.5, 1, 2) of its objects' size, as if the camera stood twice as far (0.5) or twice
as near (2). The model is not told: the detector brings each photo to the reference size by
its spec's ``@scale`` (or ``data.augment.long_side``) exactly as at scale 1.

How a photo becomes its version at factor ``f`` (same pixel size as the photo): the similarity
``x -> c + f (x - c)`` about the image centre ``c``. ``f = 2``: the centre half of the photo
enlarged twice; ``f = 0.5``: the photo halved in the middle of a canvas of the photo's size
filled with its table colour (:func:`sgdn.data.crops.dominant_colour`). Rectangles go through
the same map (centre mapped, opening and jaw times ``f``); a rectangle with a corner outside
the image is dropped and counted, and a photo with none left is not scored (counted). Depth is
left out at every scale (RGB only: the object crop finds the object by colour), so the scales
compare like with like.

Metric: the peer settings (``--angle-mode symmetric --iou raster --jaw half-opening``, 30 deg,
IoU 0.25), top-1, the model's own crop unless ``--crop``. Prints a table and writes ``--json
OUT`` (correct/total and the Wilson 95 % interval per scale, the command, machine and date);
``--record ID --data-name TEXT`` adds one record per scale to ``results/accuracy.json``
(``scripts/render_results.py`` regenerates ``docs/results*.md``); its command names each
folder of ``--data`` by a placeholder (:func:`public_spec`).

    python benchmarks/scale_sweep.py --model tabletop-small \
        --data "cornell:CORNELL_MORE@scale=0.7" --json runs/scale/more.json \
        --record ts-scale-more --data-name "Cornell pcd0200-pcd0599 (327 crops, unseen objects)"
"""

from __future__ import annotations

import argparse
import datetime
import shlex
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from sgdn.data.affine import map_rectangles, similarity_affine
from sgdn.data.crops import dominant_colour
from sgdn.data.dataset import InMemoryDataset
from sgdn.data.sample import Sample
from sgdn.geometry import rectangle_corners_array
from sgdn.metric import MetricSettings

ROOT = Path(__file__).resolve().parents[1]
PEER = MetricSettings(angle_mode="symmetric", iou="raster", jaw="half-opening")
PROTOCOL = (
    "no training on the scaled photos; top-1, symmetric angle, raster IoU, half-opening jaw (30 deg, "
    "IoU 0.25), object crop, RGB only; 0.5x = photo halved on its table colour, 2x = centre "
    "half enlarged twice (rectangles leaving the image dropped)"
)


def scaled_sample(sample: Sample, factor: float) -> tuple[Sample, int]:
    """``sample`` with its objects at ``factor`` of their size (module docstring), no depth,
    and how many rectangles left the image."""
    import cv2

    height, width = sample.image.shape[:2]
    centre = ((width - 1) / 2.0, (height - 1) / 2.0)
    affine = similarity_affine(centre, centre, 0.0, factor)
    fill = tuple(float(v) for v in dominant_colour(sample.image))
    image = cv2.warpAffine(
        sample.image, affine, (width, height), flags=cv2.INTER_AREA if factor < 1 else cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT, borderValue=fill,
    )  # fmt: skip
    rectangles = map_rectangles(sample.rectangles, affine, sample.directional)
    corners = rectangle_corners_array(rectangles).reshape(len(rectangles), -1, 2)
    inside = np.all(
        (corners[..., 0] >= -0.5) & (corners[..., 0] <= width - 0.5)
        & (corners[..., 1] >= -0.5) & (corners[..., 1] <= height - 0.5),
        axis=1,
    )  # fmt: skip
    out = replace(
        sample, image=image, rectangles=rectangles[inside], depth=None, mask=None, label=None,
        negative_rectangles=np.zeros((0, 5)),
    )  # fmt: skip
    return out, int(np.count_nonzero(~inside))


def scaled_dataset(
    dataset, factor: float, limit: int | None = None
) -> tuple[InMemoryDataset, dict]:
    """Every photo of ``dataset`` (the first ``limit``) at ``factor``, and what was dropped."""
    samples, dropped, empty = [], 0, 0
    for index in range(len(dataset) if limit is None else min(limit, len(dataset))):
        sample, lost = scaled_sample(replace(dataset[index], depth=None), factor)
        dropped += lost
        if len(sample.rectangles):
            samples.append(sample)
        else:
            empty += 1
    counts = {"dropped_rectangles": dropped, "photos_without_rectangles": empty}
    return InMemoryDataset(samples, dataset.name, dataset.gripper_base_px), counts


def sweep(detector, dataset, scales, limit=None, batch_size: int = 8) -> list[dict]:
    """One row per scale: correct, total, accuracy, Wilson 95 % interval and drop counts."""
    from sgdn.detect.evaluate import evaluate_detector
    from sgdn.sim.report import wilson_interval

    rows = []
    for factor in scales:
        scaled, counts = scaled_dataset(dataset, factor, limit)
        result, _ = evaluate_detector(detector, scaled, None, PEER, batch_size)
        correct, total = int(result["num_correct"]), int(result["num_images"])
        low, high = wilson_interval(correct, total)
        rows.append(
            {"scale": factor, "correct": correct, "total": total,
             "accuracy": correct / total if total else 0.0, "wilson95": [low, high], **counts}
        )  # fmt: skip
        print(
            f"scale {factor:g}: {correct}/{total} = {100 * rows[-1]['accuracy']:.1f} % "
            f"(95 % {100 * low:.1f}-{100 * high:.1f}); dropped {counts['dropped_rectangles']} "
            f"rectangles, {counts['photos_without_rectangles']} photos",
            flush=True,
        )
    return rows


def machine() -> str:
    """The CPU model (:func:`sgdn.runtime.cpu_capabilities`) and the cores this process may use."""
    import os

    from sgdn.runtime import cpu_capabilities

    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"{cpu_capabilities()['name']}, {cores} cores"


def recorded_command(argv: list[str], data: str) -> str:
    """The command a record keeps: ``--data`` by :func:`public_spec`, without the local files
    it wrote (``--json``, ``--results``)."""
    kept, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg in ("--json", "--results"):
            skip = True
        elif not arg.startswith(("--json=", "--results=")):
            kept.append(public_spec(arg) if arg == data else arg)
    return shlex.join(["python", "benchmarks/scale_sweep.py", *kept])


def public_spec(spec: str) -> str:
    """``spec`` with each part's folder as a placeholder, its name in capitals
    (``cornell:/data/cornell-more@scale=0.7`` -> ``cornell:CORNELL-MORE@scale=0.7``): a
    record names public data, never a local folder."""
    from sgdn.data.spec import parse_spec, split_pixel_scale, split_specs

    parts = []
    for part in split_specs(spec):
        bare, pixel_scale = split_pixel_scale(part)
        fmt, path = parse_spec(bare)
        name = path if fmt == "synth" else Path(path.rstrip("/")).name.upper()
        parts.append(f"{fmt}:{name}" + ("" if pixel_scale is None else f"@scale={pixel_scale:g}"))
    return "+".join(parts)


def records(args, rows: list[dict], command: str, cpu: str, date: str) -> list[dict]:
    """The results/accuracy.json records of a sweep, one per scale."""
    model = args.model_name or args.model or Path(args.checkpoint).name
    return [
        {
            "id": f"{args.record}-x{row['scale']:g}",
            "topic": f"{model}: objects at other sizes (camera nearer or farther)",
            "model": model,
            "data": f"{args.data_name}, objects at {row['scale']:g}x",
            "protocol": PROTOCOL,
            "metric": "top-1 accuracy, object crop",
            "correct": row["correct"],
            "total": row["total"],
            "value": round(100 * row["accuracy"], 1),
            "unit": "%",
            "command": command,
            "machine": cpu,
            "date": date,
            "note": f"{row['dropped_rectangles']} rectangles left the image and were dropped, "
            f"{row['photos_without_rectangles']} photos kept none",
        }
        for row in rows
    ]


def parse_args(argv=None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--model", help="a shipped model's name, e.g. tabletop-small")
    source.add_argument("--checkpoint", help="a checkpoint file")
    parser.add_argument("--data", required=True, help="dataset spec FORMAT:PATH[@scale=S]")
    parser.add_argument("--scales", default="0.5,1,2", help="object size factors, comma-separated")
    parser.add_argument("--crop", default="object", help="the detector's crop (object, center)")
    parser.add_argument("--limit", type=int, help="only the first N photos (a quick look)")
    parser.add_argument("--batch-size", type=int, default=8)
    parser.add_argument("--json", dest="json_out", help="write the sweep as JSON to this file")
    parser.add_argument("--record", help="record id prefix: add the rows to results/accuracy.json")
    parser.add_argument("--data-name", help="the public data's name for the record (no paths)")
    parser.add_argument(
        "--model-name", help="the record's name of the model (default: --model, or the file's)"
    )
    parser.add_argument("--results", default=str(ROOT / "results" / "accuracy.json"))
    args = parser.parse_args(argv)
    if args.record and not args.data_name:
        parser.error("--record needs --data-name (the public dataset and subset, never a path)")
    return args


def main(argv=None) -> int:
    from sgdn.data import open_dataset
    from sgdn.detect.detector import GraspDetector

    args = parse_args(argv)
    scales = [float(s) for s in args.scales.split(",")]
    if args.model:
        detector = GraspDetector.from_pretrained(args.model, crop=args.crop)
    else:
        detector = GraspDetector.from_checkpoint(args.checkpoint, crop=args.crop)
    from sgdn.data.spec import split_specs

    # Cornell's point clouds take seconds a photo to read and no scale uses depth
    cornell_only = all(part.startswith("cornell:") for part in split_specs(args.data))
    dataset = open_dataset(args.data, **({"depth": False} if cornell_only else {}))
    rows = sweep(detector, dataset, scales, args.limit, args.batch_size)
    command = recorded_command(list(sys.argv[1:] if argv is None else argv), args.data)
    cpu, date = machine(), datetime.date.today().isoformat()
    report = {"data": args.data, "model": args.model or args.checkpoint, "rows": rows,
              "protocol": PROTOCOL, "command": command, "machine": cpu, "date": date}  # fmt: skip
    if args.json_out:
        from sgdn.io import atomic_write_json

        atomic_write_json(args.json_out, report)
    if args.record:
        sys.path.insert(0, str(Path(__file__).parent))
        from _results import add_record

        for record in records(args, rows, command, cpu, date):
            add_record(args.results, record)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
