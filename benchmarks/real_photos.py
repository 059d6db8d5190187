"""The real-photos estimates of the README and the model card, by one command.

Trains each recipe (``configs/tabletop_small.yaml`` plus the overrides of :data:`RECIPES`) on
the real samples with whole objects held out, scores the last checkpoint on the held-out
objects with the peer settings (``--angle-mode symmetric --iou raster --jaw half-opening``,
top-1) and both label-free crops, and writes ``OUT/results.md`` (the table) and
``OUT/results.json`` (every row with the commands it ran, so each can be rerun alone; also
``--json FILE``). A score
over several sample sets (``--data joint``) also counts each set apart (``by_source``:
``pcd…`` ids are Cornell's). No checkpoint is picked on the held-out objects: the last one is
scored. Recipes are compared at the same number of epochs (``--epochs``), not by wall-clock
time.

Splits: Cornell samples object-wise with the object ids of
``benchmarks/cornell_samples_objects.txt`` (the folder has no z.txt), Jacquard samples
object-wise by their object hash. ``--folds K``: each recipe is trained K times, holding out
fold i (``data.num_folds=K data.fold=i``: whole objects dealt into folds of near-equal image
counts), and the held-out scores are pooled, so every sample image is scored once by a model
that never saw its object; ``--parallel N`` runs N folds side by side (one torch thread each);
``--fold-ids 0,1`` runs only those folds (a partial row). ``--train-seed N`` trains with
``train.seed=N`` (runs ``...-seedN``), ``--split-seed N`` deals the objects anew
(``data.split_seed=N``, runs ``...-splitN``): either moves a fold's score by several images.

Every recipe starts from ImageNet alone (``model.init_weights=null``), not from the config's
``tabletop-small``, which saw every sample's object. ``--init-weights CKPT|NAME`` starts every
recipe from a grasp model that never saw the held-out objects (``{fold}`` in the path: fold i
starts from that path with i in its place; runs ``...-from-X``). ``--data cornell-joint`` /
``jacquard-joint``: the shipped model's data with only that set's objects dealt into folds.

``--rescore`` scores the checkpoints an earlier call trained instead of training anew (an
interrupted one, with fewer than ``--epochs`` epochs, is resumed first), with other decoding
if asked: ``--sigma``, ``--min-opening``, ``--point-score`` and ``--tta`` pass the same
``sgdn eval`` flags (default: each checkpoint's own); ``--tag T`` names the eval files
``eval-CROP-T.json``.

    # the shipped model's estimate on unseen Cornell objects (model card), and its second deal
    python benchmarks/real_photos.py --out runs/st --folds 4 --parallel 2 --epochs 30 \
        --data cornell-joint --only "scored x2"            # and --split-seed 1
    # the 10-minute config on the same folds, each fold started from the fold's start above
    python benchmarks/real_photos.py --out runs/st --folds 4 --parallel 2 --epochs 30 \
        --data cornell --only base \
        --init-weights "runs/st/scored-x2-cornell-joint-fold{fold}of4/checkpoints/last.pt"
    # the shipped recipe over both sample sets' objects (4 or 8 folds)
    python benchmarks/real_photos.py --out runs/cv3 --folds 4 --parallel 2 --epochs 30 \
        --data joint --only "cornell x2"
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from sgdn.config import POINT_SCORES
from sgdn.detect.tta import TTA_MODES

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "data"
CONFIG = "configs/tabletop_small.yaml"
METRIC = ["--angle-mode", "symmetric", "--iou", "raster", "--jaw", "half-opening"]

DATA = {
    "cornell": (
        f"cornell:{SHARED / 'cornell-samples'}",
        ["data.object_ids=benchmarks/cornell_samples_objects.txt"],
    ),
    "jacquard": (f"jacquard:{SHARED / 'jacquard-samples'}", []),
    # the shipped model's data: both sample sets, 60 synthetic tabletop scenes in training only
    "joint": (
        f"cornell:{SHARED / 'cornell-samples'}+jacquard:{SHARED / 'jacquard-samples'}",
        [
            "data.object_ids=benchmarks/cornell_samples_objects.txt",
            "data.extra_train=synth:60:1:480:tabletop",
        ],
    ),
    # the shipped model's data with only the Cornell objects dealt into folds and scored: the
    # Jacquard scenes and the synthetic ones train in every fold (a per-fold stand-in for
    # tabletop-small that never saw the fold's Cornell objects)
    "cornell-joint": (
        f"cornell:{SHARED / 'cornell-samples'}",
        [
            "data.object_ids=benchmarks/cornell_samples_objects.txt",
            f"data.extra_train=jacquard:{SHARED / 'jacquard-samples'}+synth:60:1:480:tabletop",
        ],
    ),
    # the same with only the Jacquard objects in folds: the Cornell photos (once an epoch, as
    # data.extra_train lists its scenes) and the synthetic scenes train in every fold
    "jacquard-joint": (
        f"jacquard:{SHARED / 'jacquard-samples'}",
        [f"data.extra_train=cornell:{SHARED / 'cornell-samples'}+synth:60:1:480:tabletop"],
    ),
}

# name -> (what changes, overrides of configs/tabletop_small.yaml). Only the recipes of the
# published estimates; those of experiments that were not adopted left with their option
# (docs/experiments.md keeps each one's figure and verdict)
RECIPES: dict[str, tuple[str, list[str]]] = {
    "base": ("tabletop_small as shipped: stem and first three backbone stages frozen", []),
    "cornell x2": (
        "joint data only: every Cornell photo twice an epoch (data.train_repeats): the shipped "
        "model's recipe on --data joint",
        ["data.train_repeats=[2,1]"],
    ),
    "scored x2": (
        "every image of --data twice an epoch (data.train_repeats=[2]; data.extra_train once): "
        "the shipped recipe on --data cornell-joint",
        ["data.train_repeats=[2]"],
    ),
}


def run(command: list[str], log: Path) -> None:
    print("$", shlex.join(command), flush=True)
    with open(log, "a") as handle:
        handle.write("$ " + shlex.join(command) + "\n")
        handle.flush()
        done = subprocess.run(command, cwd=ROOT, stdout=handle, stderr=subprocess.STDOUT)
    if done.returncode:
        raise SystemExit(f"failed ({done.returncode}): see {log}")


def source_of(image_id: str) -> str:
    """The sample set an image id comes from: Cornell's are ``pcdNNNN``, Jacquard's
    ``N_<object hash>``."""
    return "cornell" if image_id.startswith("pcd") else "jacquard"


def by_source(per_image: dict) -> dict:
    """``{source: {"num_correct", "num_images"}}`` of an eval's ``per_image`` entries (image id
    -> correct), so a joint fold's score reads per sample set, as the goals are set."""
    counts: dict = {}
    for image_id, correct in per_image.items():
        count = counts.setdefault(source_of(image_id), {"num_correct": 0, "num_images": 0})
        count["num_correct"] += bool(correct)
        count["num_images"] += 1
    return counts


def train_and_score(recipe: str, data: str, args, fold: int | None) -> dict:
    """Train one recipe on one split (fold ``fold`` of ``args.folds``, or the seed-0 split) and
    score its last checkpoint on the held-out objects with both crops."""
    spec, data_overrides = DATA[data]
    _, overrides = RECIPES[recipe]
    slug = recipe.replace(", ", "-").replace(" ", "-") + f"-{data}"
    if args.train_seed:  # seed 0 keeps the directories of the runs made before the flag
        slug += f"-seed{args.train_seed}"
        overrides = [*overrides, f"train.seed={args.train_seed}"]
    if args.split_seed:  # another deal of the objects into folds (or another held-out part)
        slug += f"-split{args.split_seed}"
        overrides = [*overrides, f"data.split_seed={args.split_seed}"]
    # every recipe starts from this grasp model (its {fold}: the fold's), else from ImageNet
    # alone: the config's start (the shipped model) saw every held-out object
    init = "null"
    if args.init_weights:
        slug += f"-from-{init_name(args.init_weights)}"
        init = args.init_weights.replace("{fold}", str(fold))
    overrides = [f"model.init_weights={init}", *overrides]
    fold_overrides = []
    if fold is not None:
        slug += f"-fold{fold}of{args.folds}"
        fold_overrides = [f"data.num_folds={args.folds}", f"data.fold={fold}"]
    run_dir = Path(args.out) / slug
    log = Path(args.out) / f"{slug}.log"
    sgdn = [sys.executable, "-m", "sgdn"]
    train = [
        *sgdn, "train", "--config", CONFIG, "--data", spec, "--split", "object-wise",
        "--out", str(run_dir), "--no-progress", "--overwrite",
        f"train.epochs={args.epochs}", f"train.val_every={args.epochs}",
        *data_overrides, *overrides, *fold_overrides,
    ]  # fmt: skip
    checkpoint = run_dir / "checkpoints" / "last.pt"
    start, seconds = time.time(), None  # None: an earlier call's checkpoint, rescored
    if not (args.rescore and checkpoint.is_file()):
        run(train, log)
        seconds = time.time() - start
    elif epochs_done(checkpoint) < args.epochs:  # an interrupted run: finish it, then score
        run([*sgdn, "train", "--resume", str(run_dir), "--no-progress"], log)
        seconds = time.time() - start
    row = {"fold": fold, "train_command": train, "train_seconds": seconds}
    decoding = [] if args.sigma is None else ["--sigma", str(args.sigma)]
    if args.min_opening is not None:
        decoding += ["--min-opening", str(args.min_opening)]
    if args.point_score is not None:
        decoding += ["--point-score", args.point_score]
    if args.tta != "none":
        decoding += ["--tta", args.tta]
    for crop in ("object", "center"):
        out = run_dir / (f"eval-{crop}-{args.tag}.json" if args.tag else f"eval-{crop}.json")
        evaluate = [
            *sgdn, "eval", "--checkpoint", str(checkpoint),
            "--data", spec, "--split", "object-wise", *METRIC, "--crop", crop,
            *decoding, "--json", str(out),
        ]  # fmt: skip
        run(evaluate, log)
        result = json.loads(out.read_text())
        row[crop] = {k: result[k] for k in ("accuracy", "num_correct", "num_images")}
        row[crop]["by_source"] = by_source(result["per_image"])
        row[f"{crop}_command"] = evaluate
    return row


def init_name(value: str) -> str:
    """A short name for ``--init-weights``: a shipped model's name, or the run directory of a
    checkpoint (``runs/pre/no-cornell/checkpoints/last.pt`` -> ``no-cornell``), its ``{fold}``
    left out (``runs/st/x-fold{fold}of4/checkpoints/last.pt`` -> ``x-of4``)."""
    path = Path(value.replace("-fold{fold}", "").replace("{fold}", ""))
    if path.suffix != ".pt":
        return path.name  # a shipped model's name (or a file's, never a path: it names a run)
    return path.parent.parent.name if path.parent.name == "checkpoints" else path.stem


def epochs_done(checkpoint: Path) -> int:
    """The epochs a run's ``last.pt`` has completed (fewer than asked: it was interrupted)."""
    from sgdn.checkpoint import load_checkpoint

    return int(load_checkpoint(checkpoint)["epoch"])


def one_row(recipe: str, data: str, args) -> dict:
    """A table row: one split, or the pooled score of every fold."""
    row = {
        "recipe": recipe, "data": data, "folds": args.folds, "sigma": args.sigma,
        "min_opening": args.min_opening, "tta": args.tta, "epochs": args.epochs,
        "point_score": args.point_score,
        "fold_ids": args.fold_ids, "train_seed": args.train_seed,
        "split_seed": args.split_seed, "init_weights": args.init_weights,
    }  # fmt: skip
    if not args.folds:
        return row | train_and_score(recipe, data, args, None)
    fold_ids = args.fold_ids or list(range(args.folds))
    with ThreadPoolExecutor(args.parallel) as pool:
        parts = list(pool.map(lambda i: train_and_score(recipe, data, args, i), fold_ids))
    row["per_fold"] = parts
    row["train_seconds"] = sum(p["train_seconds"] or 0.0 for p in parts)
    for crop in ("object", "center"):
        correct = sum(p[crop]["num_correct"] for p in parts)
        images = sum(p[crop]["num_images"] for p in parts)
        row[crop] = {"accuracy": correct / images, "num_correct": correct, "num_images": images}
        row[crop]["by_source"] = pooled_sources([p[crop].get("by_source", {}) for p in parts])
    return row


def pooled_sources(parts: list[dict]) -> dict:
    """The folds' per-source counts added up."""
    pooled: dict = {}
    for part in parts:
        for source, count in part.items():
            total = pooled.setdefault(source, {"num_correct": 0, "num_images": 0})
            total["num_correct"] += count["num_correct"]
            total["num_images"] += count["num_images"]
    return pooled


def table(rows: list[dict]) -> str:
    lines = [
        "| recipe | change | data (held-out objects) | top-1, object crop | top-1, centre crop |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        cells = [_cell(row[c]) for c in ("object", "center")]
        data = row["data"] + (f", {row['folds']} folds" if row.get("folds") else "")
        if row.get("fold_ids"):
            data += f" (only folds {','.join(map(str, row['fold_ids']))})"
        lines.append(
            f"| {row['recipe']}{_start(row)}{_decoding(row)} | {RECIPES[row['recipe']][0]} | {data} "
            f"| {cells[0]} | {cells[1]} |"
        )
    folds = {row.get("folds") for row in rows} - {None}
    split = (
        f"{'/'.join(map(str, sorted(folds)))}-fold object-wise cross-validation (every image "
        f"{'of the folds run ' if any(r.get('fold_ids') for r in rows) else ''}scored once, by "
        "the model of the fold that held its object out)"
        if folds
        else "object-wise split (test fraction 0.25, seed 0 unless the row says)"
    )
    lines.append(
        f"\n{'/'.join(map(str, sorted({r.get('epochs', 20) for r in rows})))} epochs each "
        f"(results.json); {split}; Cornell "
        "objects from benchmarks/cornell_samples_objects.txt; rectangle metric top-1 with "
        "--angle-mode symmetric --iou raster --jaw half-opening; last checkpoint, decoded with "
        "its detect.sigma unless rescored (--sigma, in results.json). Produced by "
        "`python benchmarks/real_photos.py`."
    )
    return "\n".join(lines)


def _cell(score: dict) -> str:
    """``81.6 % (62/76)``, with the count of each sample set when there are several:
    ``81.6 % (62/76: cornell 44/53, jacquard 18/23)``."""
    cell = f"{100 * score['accuracy']:.1f} % ({score['num_correct']}/{score['num_images']}"
    sources = score.get("by_source", {})
    if len(sources) > 1:
        cell += ": " + ", ".join(
            f"{name} {count['num_correct']}/{count['num_images']}"
            for name, count in sorted(sources.items())
        )
    return cell + ")"


def _key(row: dict) -> tuple:
    """A row's identity: recipe, data, training seed, split seed, initial weights, folds (all, or
    the ones run), decoding."""
    folds = row.get("folds"), row.get("split_seed", 0), tuple(row.get("fold_ids") or ())
    decoding = row.get("sigma"), row.get("min_opening"), row.get("tta", "none")
    decoding += (row.get("point_score"),)
    start = row.get("train_seed", 0), row.get("init_weights")
    return row["recipe"], row["data"], *start, *folds, *decoding


def _start(row: dict) -> str:
    """``", train seed 2"`` for a row run with ``--train-seed 2`` (empty for seed 0), ``", split
    seed 1"`` for one run with ``--split-seed 1``, and ``", from no-cornell"`` for one run with
    ``--init-weights``."""
    text = f", train seed {row['train_seed']}" if row.get("train_seed") else ""
    text += f", split seed {row['split_seed']}" if row.get("split_seed") else ""
    return text + (f", from {init_name(row['init_weights'])}" if row.get("init_weights") else "")


def _decoding(row: dict) -> str:
    """The rescoring's decoding, for the table (empty: each checkpoint's own)."""
    parts = [] if row.get("sigma") is None else [f"sigma {row['sigma']:g}"]
    if row.get("min_opening") is not None:
        parts.append(f"min opening {row['min_opening']:g} px")
    if row.get("tta", "none") != "none":
        parts.append(f"tta {row['tta']}")
    if row.get("point_score") is not None:
        parts.append(f"points by {row['point_score']}")
    return f" ({', '.join(parts)})" if parts else ""


def _fold_ids(text: str) -> list[int]:
    """``"0,1"`` -> ``[0, 1]`` (the folds a partial row runs)."""
    return sorted({int(part) for part in text.split(",") if part.strip()})


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="runs/real_photos")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--only", default=";".join(RECIPES), help="recipes, separated by ;")
    parser.add_argument(
        "--data",
        default="cornell",
        help="cornell, jacquard, joint, cornell-joint, jacquard-joint, or several: cornell,joint",
    )
    parser.add_argument("--folds", type=int, default=None, help="K-fold object-wise CV")
    parser.add_argument("--parallel", type=int, default=1, help="folds trained side by side")
    parser.add_argument("--rescore", action="store_true", help="score existing checkpoints")
    parser.add_argument("--sigma", type=float, default=None, help="sgdn eval --sigma")
    parser.add_argument(
        "--min-opening", type=float, default=None, metavar="PX", help="sgdn eval --min-opening"
    )
    parser.add_argument(
        "--tta", choices=TTA_MODES, default="none", help="sgdn eval --tta (turned/mirrored copies)"
    )
    parser.add_argument(
        "--point-score", choices=POINT_SCORES, default=None,
        help="sgdn eval --point-score (default: each checkpoint's detect.point_score)",
    )  # fmt: skip
    parser.add_argument("--tag", default="", help="eval files eval-CROP-TAG.json")
    parser.add_argument("--json", default=None, metavar="OUT", help="also write results.json here")
    parser.add_argument(
        "--fold-ids", default=None, type=_fold_ids, help="only these folds, e.g. 0,1"
    )
    parser.add_argument(
        "--train-seed", type=int, default=0, metavar="N",
        help="train.seed=N for every recipe (runs and rows named ...-seedN; 0: as before)",
    )  # fmt: skip
    parser.add_argument(
        "--split-seed", type=int, default=0, metavar="N",
        help="data.split_seed=N: another deal of the objects into folds (runs ...-splitN)",
    )  # fmt: skip
    parser.add_argument(
        "--init-weights", default=None, metavar="CKPT|NAME",
        help="model.init_weights for every recipe: a grasp model to start from (runs ...-from-X)",
    )  # fmt: skip
    args = parser.parse_args()
    if args.fold_ids and not (args.folds and all(0 <= i < args.folds for i in args.fold_ids)):
        parser.error(f"--fold-ids {args.fold_ids} needs --folds K with every id in 0..K-1")
    if args.fold_ids == list(range(args.folds or 0)):
        args.fold_ids = None  # every fold: the whole row, keyed and labelled as one
    Path(args.out).mkdir(parents=True, exist_ok=True)
    results = Path(args.out) / "results.json"
    done = json.loads(results.read_text()) if results.exists() else []
    for recipe in args.only.split(";"):
        for data in args.data.split(","):
            key = _key({**vars(args), "recipe": recipe, "data": data})
            if not args.rescore and any(_key(r) == key for r in done):
                continue  # kept from an earlier, interrupted call
            row = one_row(recipe, data, args)
            # read again: another call may have added rows meanwhile
            done = json.loads(results.read_text()) if results.exists() else []
            done = [r for r in done if _key(r) != _key(row)] + [row]
            results.write_text(json.dumps(done, indent=1))
            (Path(args.out) / "results.md").write_text(table(done) + "\n")
    if args.json:
        Path(args.json).write_text(json.dumps(done, indent=1))
    print(table(done))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
