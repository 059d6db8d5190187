"""``sgdn relabel``: write triangle labels (the authors' text format) for any dataset."""

from __future__ import annotations

import argparse

NAME = "relabel"
HELP = "Label a dataset for the three-finger gripper from rectangles, masks, or both."


def add_arguments(parser: argparse.ArgumentParser) -> None:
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


def relabel_sample(sample, source: str):
    """The sample with a new label (and directional rectangles when masks were used)."""
    from dataclasses import replace

    from sgdn.data.labeller import label_from_mask, occupancy_from, refine_rectangles
    from sgdn.data.labels import label_from_rectangles

    has_geometry = sample.mask is not None or sample.depth is not None
    if source == "auto":
        source = "both" if has_geometry else "rectangles"
    if source in ("masks", "both") and not has_geometry:
        raise ValueError(f"{sample.source}: --source {source} needs a mask or depth map")
    shape = sample.image.shape[:2]
    if source == "rectangles":
        label = label_from_rectangles(sample.rectangles, shape, directional=sample.directional)
        return replace(sample, label=label)
    if source == "masks":
        label, rects = label_from_mask(sample.mask, sample.depth)
        return replace(sample, label=label, rectangles=rects, directional=True)
    rects = sample.rectangles
    if not sample.directional:
        rects = refine_rectangles(rects, occupancy_from(sample.mask, sample.depth))
    label = label_from_rectangles(rects, shape, directional=True)
    return replace(sample, label=label, rectangles=rects, directional=True)


class _Relabelled:
    def __init__(self, dataset, source: str, limit: int | None) -> None:
        self.dataset, self.source = dataset, source
        self.num = len(dataset) if limit is None else min(limit, len(dataset))

    def __len__(self) -> int:
        return self.num

    def __getitem__(self, index: int):
        return relabel_sample(self.dataset[index], self.source)


def run(args: argparse.Namespace) -> int:
    from sgdn.data import open_dataset
    from sgdn.data.writers import write_dataset

    dataset = open_dataset(args.data)
    wrapped = _Relabelled(dataset, args.source, args.limit)
    out = write_dataset(
        wrapped, args.out, "sgdn", meta={"relabelled_from": args.data, "source": args.source}
    )
    print(f"relabelled {len(wrapped)} images of {args.data} into {out} (source: {args.source})")
    return 0
