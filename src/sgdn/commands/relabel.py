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
    defaults = _default_gripper()
    parser.add_argument(
        "--base-px",
        type=float,
        default=defaults.base_px,
        help=f"gripper base d in image pixels (default {defaults.base_px:g}, the paper's)",
    )
    parser.add_argument(
        "--max-opening-px",
        type=float,
        default=defaults.max_opening_px,
        help=f"gripper stroke in image pixels (default {defaults.max_opening_px:g}); scale it "
        "with the image, e.g. about 3x for 1024 px Jacquard scenes",
    )
    parser.add_argument(
        "--finger-radius-px", type=float, default=defaults.finger_radius_px,
        help=f"fingertip footprint radius in pixels (default {defaults.finger_radius_px:g})",
    )  # fmt: skip


def _default_gripper():
    from sgdn.data.labeller import GripperConfig

    return GripperConfig()


def gripper_from_args(args: argparse.Namespace):
    """The labeller's :class:`~sgdn.data.labeller.GripperConfig` from the command's flags."""
    from dataclasses import replace

    return replace(
        _default_gripper(),
        base_px=args.base_px,
        max_opening_px=args.max_opening_px,
        finger_radius_px=args.finger_radius_px,
    )


def relabel_sample(sample, source: str, gripper=None):
    """The sample with a new label (and directional rectangles when masks were used).

    ``gripper`` (a :class:`~sgdn.data.labeller.GripperConfig`, pixels) defaults to the paper's.
    """
    from dataclasses import replace

    from sgdn.data.labeller import label_from_mask, occupancy_from, refine_rectangles
    from sgdn.data.labels import label_from_rectangles

    has_geometry = sample.mask is not None or sample.depth is not None
    if source == "auto":
        source = "both" if has_geometry else "rectangles"
    if source in ("masks", "both") and not has_geometry:
        raise ValueError(f"{sample.source}: --source {source} needs a mask or depth map")
    gripper = gripper or _default_gripper()
    shape = sample.image.shape[:2]
    if source == "rectangles":
        label = label_from_rectangles(sample.rectangles, shape, directional=sample.directional)
        return replace(sample, label=label)
    if source == "masks":
        label, rects = label_from_mask(sample.mask, sample.depth, gripper)
        return replace(sample, label=label, rectangles=rects, directional=True)
    rects = sample.rectangles
    if not sample.directional:
        rects = refine_rectangles(rects, occupancy_from(sample.mask, sample.depth), gripper)
    label = label_from_rectangles(rects, shape, directional=True)
    return replace(sample, label=label, rectangles=rects, directional=True)


class _Relabelled:
    def __init__(self, dataset, source: str, limit: int | None, gripper) -> None:
        self.dataset, self.source, self.gripper = dataset, source, gripper
        self.num = len(dataset) if limit is None else min(limit, len(dataset))

    def __len__(self) -> int:
        return self.num

    def __getitem__(self, index: int):
        return relabel_sample(self.dataset[index], self.source, self.gripper)


def run(args: argparse.Namespace) -> int:
    from sgdn.data import open_dataset
    from sgdn.data.writers import write_dataset

    dataset = open_dataset(args.data)
    wrapped = _Relabelled(dataset, args.source, args.limit, gripper_from_args(args))
    out = write_dataset(
        wrapped, args.out, "sgdn", meta={"relabelled_from": args.data, "source": args.source}
    )
    print(f"relabelled {len(wrapped)} images of {args.data} into {out} (source: {args.source})")
    return 0
