"""Fine-tuning on a few photos of one's own objects: how much it adds to the zero-shot model.

A user with new objects labels a few photos of each and fine-tunes the shipped model on them
(``sgdn train --config configs/tabletop_small.yaml --init-weights tabletop-small --data ...``).
This measures that step on the real samples without ever scoring an image the model trained
on: the fold checkpoints of ``benchmarks/real_photos.py --folds K`` never saw their held-out
objects (they stand in for ``tabletop-small`` and the user's new objects). For each fold, the
held-out images of each object are sorted by id; the first half (rounded down, at least one)
become the user's labelled photos, the rest the photos scored. Each fold model is scored on
those test photos as it is (zero-shot) and after fine-tuning on the labelled ones, with the
peer metric (top-1, ``--angle-mode symmetric --iou raster --jaw half-opening``) and the
checkpoint's own decoding and crop.

    python benchmarks/real_photos.py --out runs/cv --folds 4 --parallel 2 --epochs 30 \\
        --data joint --only "cornell x2"                      # the fold models, if not there
    python benchmarks/fine_tune_own.py --runs runs/cv/cornell-x2-joint --folds 4 --out runs/ft

The fine-tuning recipe is fixed here (``TUNE``: 20 epochs at learning rate 3e-4, no decay,
the config's frozen stages and augmentation), not chosen on the scored photos.

``--mixed`` also measures the other way to use the labelled photos: training the shipped
recipe anew on the samples the fold model trained on plus the labelled photos, the labelled
photos twice an epoch (``data.train_repeats``; the samples' Cornell photos twice and Jacquard
scenes once, as the shipped recipe; the 60 synthetic scenes once), scored on the same photos.
Fixed beforehand too: the shipped recipe's 30 epochs from ImageNet alone
(``model.init_weights=null``: the config's start, the shipped model, saw the held-out objects),
nothing tuned.

The images are linked (not copied) into ``OUT/data/foldF/{tune,test,train}``, in the layouts
the datasets ship in. Writes ``OUT/results.json`` (and ``--json FILE``) and prints a table;
every command is printed and kept.

    python benchmarks/fine_tune_own.py --runs runs/cv/cornell-x2-joint --folds 4 --out runs/ft \
        --mixed --parallel 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

# real_photos: benchmarks/ beside this file
from real_photos import CONFIG, METRIC, ROOT, SHARED, by_source, pooled_sources, run, source_of

from sgdn.data.spec import image_id_of_file
from sgdn.data.splits import read_id_list, read_object_ids

CORNELL_OBJECTS = ROOT / "benchmarks" / "cornell_samples_objects.txt"
TUNE = ["train.epochs=20", "train.val_every=20", "train.lr=3e-4", "train.lr_milestones=[]"]
# --mixed: the shipped recipe's data rule (README "Real photos"), the labelled photos twice
REPEATS = {"cornell": 2, "jacquard": 1, "own": 2}
SYNTHETIC = "data.extra_train=synth:60:1:480:tabletop"


def object_of(image_id: str, cornell: dict[str, str]) -> str:
    """Cornell ids by the object list, Jacquard ids ``<k>_<hash>`` by their hash."""
    return cornell.get(image_id) or image_id.split("_", 1)[1]


def halves(ids: list[str], cornell: dict[str, str]) -> tuple[list[str], list[str]]:
    """(labelled, scored) image ids: per object, the first half by id (at least one), the rest."""
    by_object: dict[str, list[str]] = {}
    for image_id in sorted(ids):
        by_object.setdefault(object_of(image_id, cornell), []).append(image_id)
    tune, test = [], []
    for images in by_object.values():
        cut = max(1, len(images) // 2)
        tune += images[:cut]
        test += images[cut:]
    return tune, test


def link_images(ids: list[str], folder: Path) -> list[tuple[str, str]]:
    """Link the files of ``ids`` into ``folder/cornell`` and ``folder/jacquard`` as the samples
    lay them out; ``(kind, --data spec)`` of each part that got images (ids of neither sample
    set, e.g. synthetic scenes in a split file, are left out)."""
    parts = []
    for kind, pattern in (("cornell", "pcd*r.png"), ("jacquard", "*_RGB.png")):
        source = SHARED / f"{kind}-samples"
        wanted = {i for i in ids if source_of(i) == kind}
        linked = False
        for image in sorted(source.rglob(pattern)):
            image_id = image_id_of_file(image)
            if image_id not in wanted:
                continue
            linked = True
            target = folder / kind / image.parent.relative_to(source)
            target.mkdir(parents=True, exist_ok=True)
            for file in image.parent.glob(f"{image_id}*"):
                link = target / file.name
                if not link.exists():
                    os.symlink(file, link)
        if linked:
            parts.append((kind, f"{kind}:{folder / kind}"))
    return parts


def spec_of(parts: list[tuple[str, str]]) -> str:
    """The ``--data`` spec of :func:`link_images`'s parts."""
    return "+".join(spec for _, spec in parts)


def score(checkpoint: Path, spec: str, out: Path, log: Path) -> dict:
    sgdn = [sys.executable, "-m", "sgdn"]
    command = [
        *sgdn, "eval", "--checkpoint", str(checkpoint), "--data", spec, "--split", "all",
        *METRIC, "--json", str(out),
    ]  # fmt: skip
    run(command, log)
    result = json.loads(out.read_text())
    return {"num_correct": result["num_correct"], "num_images": result["num_images"],
            "per_image": result["per_image"], "command": command}  # fmt: skip


def one_fold(fold: int, args, cornell: dict[str, str]) -> dict:
    run_dir = Path(f"{args.runs}-fold{fold}of{args.folds}")
    source = run_dir / "checkpoints" / "last.pt"
    held_out = read_id_list(run_dir / "splits" / "val.txt")
    tune, test = halves(held_out, cornell)
    data = Path(args.out) / "data" / f"fold{fold}"
    own = link_images(tune, data / "tune")
    tune_spec, test_spec = spec_of(own), spec_of(link_images(test, data / "test"))
    out = Path(args.out) / f"fold{fold}"
    log = Path(args.out) / f"fold{fold}.log"
    tuned = out / "checkpoints" / "last.pt"
    train = [
        sys.executable, "-m", "sgdn", "train", "--config", CONFIG, "--data", tune_spec,
        "--split", "none", "--init-weights", str(source), "--out", str(out), "--no-progress",
        "--overwrite", *TUNE,
    ]  # fmt: skip
    if not tuned.is_file():
        run(train, log)
    row = {
        "fold": fold, "tune": tune, "test": test, "train_command": train,
        "zero_shot": score(source, test_spec, out.parent / f"fold{fold}-zero-shot.json", log),
        "fine_tuned": score(tuned, test_spec, out.parent / f"fold{fold}-fine-tuned.json", log),
    }  # fmt: skip
    if args.mixed:
        trained_on = read_id_list(run_dir / "splits" / "train.txt")
        samples = link_images(trained_on, data / "train")
        mixed, command = train_mixed(samples, own, out.parent / f"fold{fold}-mixed")
        row["mixed_command"] = command
        row["mixed"] = score(mixed, test_spec, out.parent / f"fold{fold}-mixed.json", log)
    return row


def train_mixed(samples: list[tuple[str, str]], own: list[tuple[str, str]], out: Path):
    """Train the shipped recipe anew on ``samples`` plus the labelled photos ``own`` (each
    ``(kind, spec)`` parts, :data:`REPEATS` copies an epoch); ``(last checkpoint, command)``."""
    parts = samples + [("own", spec) for _, spec in own]
    repeats = ",".join(str(REPEATS[kind]) for kind, _ in parts)
    command = [
        sys.executable, "-m", "sgdn", "train", "--config", CONFIG,
        "--data", spec_of(parts), "--split", "none", SYNTHETIC, "model.init_weights=null",
        f"data.train_repeats=[{repeats}]", "train.epochs=30", "train.val_every=30",
        "--out", str(out), "--no-progress", "--overwrite",
    ]  # fmt: skip
    checkpoint = out / "checkpoints" / "last.pt"
    if not checkpoint.is_file():
        run(command, Path(f"{out}.log"))
    return checkpoint, command


def table(rows: list[dict]) -> str:
    kinds = [k for k in ("zero_shot", "fine_tuned", "mixed") if all(k in r for r in rows)]
    names = {
        "zero_shot": "zero-shot",
        "fine_tuned": "fine-tuned",
        "mixed": "trained anew with them",
    }
    lines = [
        "| fold | labelled photos | scored photos | " + " | ".join(names[k] for k in kinds) + " |",
        "|---|---|---|" + "---|" * len(kinds),
    ]
    for row in rows:
        scores = [f"{row[k]['num_correct']}/{row[k]['num_images']}" for k in kinds]
        lines.append(
            f"| {row['fold']} | {len(row['tune'])} | {len(row['test'])} | {' | '.join(scores)} |"
        )
    pooled = {k: pooled_sources([by_source(r[k]["per_image"]) for r in rows]) for k in kinds}
    for source in ("cornell", "jacquard"):
        counts = [str(pooled[k].get(source, {}).get("num_correct", 0)) for k in kinds]
        images = sum(1 for r in rows for i in r["test"] if source_of(i) == source)
        lines.append(f"| {source} | | {images} | {' | '.join(counts)} |")
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", required=True, help="fold run directories RUNS-foldFofK")
    parser.add_argument("--folds", type=int, default=4)
    parser.add_argument("--out", default="runs/fine_tune_own")
    parser.add_argument("--mixed", action="store_true", help="also train anew with the photos")
    parser.add_argument("--parallel", type=int, default=1, help="folds trained side by side")
    parser.add_argument("--json", default=None, metavar="OUT", help="also write the rows here")
    args = parser.parse_args()
    Path(args.out).mkdir(parents=True, exist_ok=True)
    cornell = read_object_ids(CORNELL_OBJECTS)
    with ThreadPoolExecutor(args.parallel) as pool:
        rows = list(pool.map(lambda fold: one_fold(fold, args, cornell), range(args.folds)))
    for path in filter(None, (Path(args.out) / "results.json", args.json)):
        Path(path).write_text(json.dumps(rows, indent=1))
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
