"""``sgdn relabel``: write triangle labels (the authors' text format) for any dataset."""

from __future__ import annotations

import argparse
import sys

NAME = "relabel"
HELP = "Label a dataset for the three-finger gripper from rectangles, masks, or both."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sgdn.gripper import PAPER_GRIPPER

    parser.add_argument("--data", required=True, help="dataset spec FORMAT:PATH")
    parser.add_argument("--out", required=True, help="output folder (sgdn layout)")
    parser.add_argument(
        "--source",
        choices=["auto", "rectangles", "masks", "both"],
        default="auto",
        help="rectangles: thin regions, both directions; masks: the geometric labeller; "
        "both: rectangles whose theta / theta+pi the mask shows feasible. auto: both when a "
        "sample has a mask or depth, else rectangles",
    )
    parser.add_argument("--limit", type=int, default=None, help="only the first N samples")
    parser.add_argument(
        "--base-px",
        type=float,
        default=PAPER_GRIPPER.base_px,
        help=f"gripper base d in image pixels (default {PAPER_GRIPPER.base_px:g}, the paper's)",
    )
    parser.add_argument(
        "--max-opening-px",
        type=float,
        default=PAPER_GRIPPER.max_opening_px,
        help=f"gripper stroke in image pixels (default {PAPER_GRIPPER.max_opening_px:g}); scale it "
        "with the image, e.g. about 3x for 1024 px Jacquard scenes",
    )
    parser.add_argument(
        "--finger-radius-px", type=float, default=PAPER_GRIPPER.finger_radius_px,
        help=f"fingertip footprint radius in pixels (default {PAPER_GRIPPER.finger_radius_px:g})",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from sgdn.data import open_dataset
    from sgdn.data.relabel import RelabelledDataset
    from sgdn.data.writers import write_dataset
    from sgdn.gripper import GripperPixels

    gripper = GripperPixels(
        base_px=args.base_px,
        max_opening_px=args.max_opening_px,
        finger_radius_px=args.finger_radius_px,
    )
    relabelled = RelabelledDataset(open_dataset(args.data), args.source, gripper, args.limit)
    # the list is filled while the samples are written, before synth.json is
    meta = {"relabelled_from": args.data, "source": args.source}
    meta["empty_labels"] = relabelled.empty_labels
    skipped: list[str] = []
    out = write_dataset(relabelled, args.out, "sgdn", meta=meta, skipped=skipped)
    written = len(relabelled) - len(skipped)
    print(f"relabelled {written} images of {args.data} into {out} (source: {args.source})")
    for line in skipped:
        print(f"  skipped {line}", file=sys.stderr)
    if skipped:
        print(f"skipped {len(skipped)} unreadable image(s), named in {out}/synth.json")
    empty = relabelled.empty_labels
    if empty:
        print(
            f"warning: {len(empty)} of {written} image(s) got no grasp pixel from --source "
            f"{args.source} ({', '.join(empty[:5])}{', ...' if len(empty) > 5 else ''}; all "
            f"named in {out}/synth.json): they train as empty targets",
            file=sys.stderr,
        )
    return 1 if skipped or empty else 0  # finished, but not every image got a label
