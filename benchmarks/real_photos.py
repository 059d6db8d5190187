"""The real-photos results table of the README, by one command.

Trains each recipe (``configs/tabletop_small.yaml`` plus the overrides of one lever) on the
real samples with whole objects held out, scores the last checkpoint on the held-out objects
with the peer settings (``--angle-mode symmetric --iou raster --jaw half-opening``, top-1) and
both label-free crops, and writes ``OUT/results.md`` (the table) and ``OUT/results.json``.
Every command it runs is printed and kept in the JSON, so each row can be rerun alone.

Splits: Cornell samples object-wise with the object ids of
``benchmarks/cornell_samples_objects.txt`` (the folder has no z.txt), Jacquard samples
object-wise by their object hash; ``data.test_fraction`` 0.25, ``data.split_seed`` 0. No
checkpoint is picked on the held-out objects: the last one is scored.

    python benchmarks/real_photos.py --out runs/real_photos            # every recipe
    python benchmarks/real_photos.py --out runs/rp --only "base;no pretraining" --data cornell
    python benchmarks/real_photos.py --out runs/rp --only "base;all stages" --data joint --epochs 30

Recipes are compared at the same number of epochs (``--epochs``), not by wall-clock time.
"""

from __future__ import annotations

import argparse
import json
import shlex
import subprocess
import sys
import time
from pathlib import Path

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
}

# name -> (what changes, overrides of configs/tabletop_small.yaml)
RECIPES: dict[str, tuple[str, list[str]]] = {
    "base": ("tabletop_small as shipped: stem and first three backbone stages frozen", []),
    "base, split seed 1": ("as shipped, other held-out objects", ["data.split_seed=1"]),
    "all stages": ("every backbone stage fine-tunes", ["model.frozen_stages=0"]),
    "all stages, split seed 1": (
        "every stage fine-tunes, other held-out objects",
        ["model.frozen_stages=0", "data.split_seed=1"],
    ),
    "frozen-3": ("stem and first two stages frozen", ["model.frozen_stages=3"]),
    "batch 8": ("batch 8, learning rate 5e-4", ["train.batch_size=8", "train.lr=5e-4"]),
    "angle weight 4": ("angle loss weight 4", ["loss.angle_weight=4"]),
    "no pretraining": (
        "random backbone init, every stage trains",
        ["model.pretrained=null", "model.frozen_stages=0"],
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


def one_row(recipe: str, data: str, args) -> dict:
    spec, data_overrides = DATA[data]
    _, overrides = RECIPES[recipe]
    slug = recipe.replace(", ", "-").replace(" ", "-")
    run_dir = Path(args.out) / f"{slug}-{data}"
    log = Path(args.out) / f"{slug}-{data}.log"
    sgdn = [sys.executable, "-m", "sgdn"]
    train = [
        *sgdn, "train", "--config", CONFIG, "--data", spec, "--split", "object-wise",
        "--out", str(run_dir), "--no-progress", "--overwrite",
        f"train.epochs={args.epochs}", f"train.val_every={args.epochs}",
        *data_overrides, *overrides,
    ]  # fmt: skip
    start = time.time()
    run(train, log)
    seconds = time.time() - start
    row = {"recipe": recipe, "data": data, "train_command": train, "train_seconds": seconds}
    for crop in ("object", "center"):
        out = run_dir / f"eval-{crop}.json"
        evaluate = [
            *sgdn, "eval", "--checkpoint", str(run_dir / "checkpoints" / "last.pt"),
            "--data", spec, "--split", "object-wise", *METRIC, "--crop", crop,
            "--json", str(out),
        ]  # fmt: skip
        run(evaluate, log)
        result = json.loads(out.read_text())
        row[crop] = {k: result[k] for k in ("accuracy", "num_correct", "num_images")}
        row[f"{crop}_command"] = evaluate
    return row


def table(rows: list[dict], epochs: int) -> str:
    lines = [
        "| recipe | change | data (held-out objects) | top-1, object crop | top-1, centre crop |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        cells = [
            f"{100 * row[c]['accuracy']:.1f} % ({row[c]['num_correct']}/{row[c]['num_images']})"
            for c in ("object", "center")
        ]
        lines.append(
            f"| {row['recipe']} | {RECIPES[row['recipe']][0]} | {row['data']} | "
            f"{cells[0]} | {cells[1]} |"
        )
    lines.append(
        f"\n{epochs} epochs each; object-wise split (test fraction 0.25, seed 0 unless the row says; Cornell "
        "objects from benchmarks/cornell_samples_objects.txt); rectangle metric top-1 with "
        "--angle-mode symmetric --iou raster --jaw half-opening; last checkpoint. Produced by "
        "`python benchmarks/real_photos.py`."
    )
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="runs/real_photos")
    parser.add_argument("--epochs", type=int, default=20)
    parser.add_argument("--only", default=";".join(RECIPES), help="recipes, separated by ;")
    parser.add_argument(
        "--data", default="cornell", help="cornell, jacquard, joint, or several: cornell,joint"
    )
    args = parser.parse_args()
    Path(args.out).mkdir(parents=True, exist_ok=True)
    results = Path(args.out) / "results.json"
    done = json.loads(results.read_text()) if results.exists() else []
    for recipe in args.only.split(";"):
        for data in args.data.split(","):
            if any(r["recipe"] == recipe and r["data"] == data for r in done):
                continue  # kept from an earlier, interrupted call
            row = one_row(recipe, data, args)
            # read again: another call may have added rows meanwhile
            done = json.loads(results.read_text()) if results.exists() else []
            done = [r for r in done if (r["recipe"], r["data"]) != (recipe, data)] + [row]
            results.write_text(json.dumps(done, indent=1))
            (Path(args.out) / "results.md").write_text(table(done, args.epochs) + "\n")
    print(table(done, args.epochs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
