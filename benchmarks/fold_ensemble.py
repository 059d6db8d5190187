"""Several models of one fold together: how much averaging them would add on held-out objects.

Every cross-validation fold of ``benchmarks/real_photos.py --folds K`` can be trained by more
than one recipe (or seed); the models of a fold all held out the same objects. This scores, on
each fold's held-out images (nothing any member trained on):

* each member alone (its checkpoint's crop and decoding, as ``sgdn eval`` does);
* ``ensemble``: one detector whose network maps are the mean of the members' (confidence,
  angle and width logits averaged before decoding; the members must see the same input: size,
  scale and crop). It costs the members' time added up, so it is not a model to ship as it is
  but what distilling them into one model could aim at;
* ``soup`` (``--soup``): one model whose weights are the members' mean (the members start from
  the same ImageNet backbone and training seed's head init unless a seed differs), at one
  model's time.

Peer metric: top-1, ``--angle-mode symmetric --iou raster --jaw half-opening``. The first
member's decoding (crop, sigma, minimum opening, threshold) decodes the ensemble and the soup.

    python benchmarks/real_photos.py --out runs/cv --folds 4 --parallel 2 --epochs 30 \\
        --data joint --only "cornell x2;cornell x2, seed 1"   # the fold models, if not there
    python benchmarks/fold_ensemble.py --folds 4 --soup --out runs/ens/results.json \\
        --runs runs/cv/cornell-x2-joint runs/cv/cornell-x2-seed-1-joint

Run from the repository root (the fold checkpoints name their object list relative to it).
``--runs`` takes run-directory prefixes as ``benchmarks/fine_tune_own.py`` does (``PREFIX-foldFofK``
is fold F's run); ``--fold-ids 0,1`` scores only those folds. Writes the JSON (atomically) and
prints a table: correct images per sample set, per fold and pooled.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from dataclasses import asdict
from pathlib import Path

import torch

# real_photos: benchmarks/ beside this file
from real_photos import DATA, _fold_ids, by_source, pooled_sources

from sgdn.checkpoint import load_checkpoint
from sgdn.data import open_dataset
from sgdn.data.splits import held_out_ids
from sgdn.detect.detector import GraspDetector, eval_scale
from sgdn.detect.evaluate import evaluate_detector
from sgdn.detect.tta import mean_outputs
from sgdn.io import atomic_write_json
from sgdn.metric import MetricSettings

SETTINGS = MetricSettings(angle_mode="symmetric", iou="raster", jaw="half-opening")


def mean_network(detectors: list[GraspDetector]):
    """A ``network(batch)`` whose outputs are the mean of every detector's, field by field."""
    networks = [d.network for d in detectors]

    def network(batch: torch.Tensor):
        return mean_outputs(net(batch) for net in networks)

    return network


def soup_checkpoint(paths: list[Path], out: Path) -> Path:
    """The first checkpoint with its model weights replaced by the mean of every checkpoint's
    (floating-point tensors; integer buffers such as batch-norm counters kept from the first)."""
    loaded = [load_checkpoint(p) for p in paths]
    first = loaded[0]["model"]
    mismatched = [
        str(p) for p, c in zip(paths, loaded, strict=True) if c["model"].keys() != first.keys()
    ]
    if mismatched:
        raise SystemExit(
            f"cannot average weights of different networks: {mismatched[0]} vs {paths[0]}"
        )
    averaged = {
        name: torch.stack([c["model"][name].float() for c in loaded]).mean(0).to(value.dtype)
        if value.is_floating_point()
        else value
        for name, value in first.items()
    }
    torch.save({**loaded[0], "model": averaged}, out)
    return out


def score(detector: GraspDetector, dataset, ids: list[str]) -> dict:
    result, _ = evaluate_detector(detector, dataset, ids, SETTINGS)
    return {"num_correct": result["num_correct"], "num_images": result["num_images"],
            "by_source": by_source(result["per_image"]), "per_image": result["per_image"]}  # fmt: skip


def one_fold(fold: int, args, dataset) -> dict:
    paths = [
        Path(f"{prefix}-fold{fold}of{args.folds}") / "checkpoints" / "last.pt"
        for prefix in args.runs
    ]
    missing = [str(p) for p in paths if not p.is_file()]
    if missing:
        raise SystemExit(
            f"no checkpoint {missing[0]}: train the fold with benchmarks/real_photos.py"
        )
    members = [GraspDetector.from_checkpoint(p) for p in paths]
    held = [held_out_ids(dataset, m.config.data, "object-wise") for m in members]
    if any(ids != held[0] for ids in held):
        raise SystemExit(
            f"fold {fold}: the members held out different images (split settings differ)"
        )
    inputs = {(m.config.model.input_size, eval_scale(m.config), m.crop) for m in members}
    if len(inputs) > 1:
        raise SystemExit(
            f"fold {fold}: the members see different inputs (size, scale, crop): {inputs}"
        )
    print(f"fold {fold}: {len(held[0])} held-out images, {len(paths)} members", file=sys.stderr)
    row = {"fold": fold, "members": [str(p) for p in paths]}
    row["single"] = [score(m, dataset, held[0]) for m in members]
    ensemble = GraspDetector.from_checkpoint(paths[0])
    ensemble.network = mean_network(members)
    row["ensemble"] = score(ensemble, dataset, held[0])
    if args.soup:
        with tempfile.TemporaryDirectory() as folder:
            soup = soup_checkpoint(paths, Path(folder) / "soup.pt")
            row["soup"] = score(GraspDetector.from_checkpoint(soup), dataset, held[0])
    return row


def _cell(part: dict) -> str:
    sources = sorted(part["by_source"].items())
    return ", ".join(f"{n} {c['num_correct']}/{c['num_images']}" for n, c in sources)


def table(rows: list[dict], kinds: list[str], members: list[str]) -> str:
    names = [f"member {i}" for i in range(len(members))] + kinds
    lines = ["| fold | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for row in rows:
        parts = row["single"] + [row[k] for k in kinds]
        lines.append(f"| {row['fold']} | " + " | ".join(_cell(p) for p in parts) + " |")
    pooled = [
        {"by_source": pooled_sources([r["single"][i]["by_source"] for r in rows])}
        for i in range(len(members))
    ] + [{"by_source": pooled_sources([r[k]["by_source"] for r in rows])} for k in kinds]
    lines.append("| all | " + " | ".join(_cell(p) for p in pooled) + " |")
    lines.append("")
    lines += [f"member {i}: {m}" for i, m in enumerate(members)]
    lines.append("top-1, --angle-mode symmetric --iou raster --jaw half-opening, last checkpoints")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", nargs="+", required=True, help="run prefixes (PREFIX-foldFofK)")
    parser.add_argument("--folds", type=int, required=True, help="K of the cross-validation")
    parser.add_argument(
        "--fold-ids", default=None, type=_fold_ids, help="only these folds, e.g. 0,1"
    )
    parser.add_argument(
        "--data", default="joint", choices=sorted(DATA), help="real_photos.py --data"
    )
    parser.add_argument("--soup", action="store_true", help="also score the mean of the weights")
    parser.add_argument("--out", default="runs/fold_ensemble/results.json")
    args = parser.parse_args()
    if len(args.runs) < 2:
        parser.error("--runs needs at least two run prefixes to average")
    folds = args.fold_ids or list(range(args.folds))
    if any(not 0 <= f < args.folds for f in folds):
        parser.error(f"--fold-ids must be in 0..{args.folds - 1}, got {args.fold_ids}")
    dataset = open_dataset(DATA[args.data][0])
    rows = [one_fold(f, args, dataset) for f in folds]
    kinds = ["ensemble", "soup"] if args.soup else ["ensemble"]
    print(table(rows, kinds, args.runs))
    atomic_write_json(args.out, {"runs": args.runs, "folds": args.folds, "fold_ids": folds,
                                 "settings": asdict(SETTINGS), "rows": rows})  # fmt: skip
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
