"""``sgdn label``: label three-finger grasps on a folder of images in the web app."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "label"
HELP = "Label three-finger grasps on a folder of images in the browser (saves sgdn: labels)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from sgdn.gripper import PAPER_GRIPPER

    parser.add_argument("--images", required=True, help="folder of images to label (recursive)")
    parser.add_argument(
        "--out", required=True,
        help="output folder: <id>Label.txt, <id>cpos.txt, <id>Grasps.json and the image, "
        "loadable as sgdn:OUT",
    )  # fmt: skip
    parser.add_argument(
        "--data", default=None,
        help="dataset spec FORMAT:PATH whose labels pre-fill the images it has (region labels, "
        "or Cornell / Jacquard rectangles as editable grasps)",
    )  # fmt: skip
    parser.add_argument(
        "--assist", default=None, metavar="CKPT|NAME|geometric",
        help="pre-fill new images: 'geometric' (the geometric labeller on <id>mask.png / "
        "<id>d.tiff beside the image or --data's masks and depth), a checkpoint or the name of "
        "a model shipped with sgdn (e.g. tabletop-small): the model's detections",
    )  # fmt: skip
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="port (8000)")
    parser.add_argument("--device", default="cpu", help="where an --assist model runs (cpu)")
    parser.add_argument(
        "--base-px", type=float, default=None,
        help="gripper base d in image pixels (default: --data's, else the --assist model's, "
        f"else {PAPER_GRIPPER.base_px:g})",
    )  # fmt: skip
    parser.add_argument(
        "--max-opening-px", type=float, default=PAPER_GRIPPER.max_opening_px,
        help="gripper stroke in image pixels for the geometric labeller "
        f"({PAPER_GRIPPER.max_opening_px:g})",
    )  # fmt: skip
    parser.add_argument(
        "--finger-radius-px", type=float, default=PAPER_GRIPPER.finger_radius_px,
        help="fingertip radius in pixels for the geometric labeller "
        f"({PAPER_GRIPPER.finger_radius_px:g})",
    )  # fmt: skip
    parser.add_argument(
        "--no-browser", action="store_true", help="do not open the page in a browser"
    )


def run(args: argparse.Namespace) -> int:
    from sgdn.label.session import LabelSettings
    from sgdn.serve.server import serve_label

    assist = assist_source(args.assist)
    settings = LabelSettings(
        images=Path(args.images), out=Path(args.out), data=args.data, assist=assist,
        base_px=args.base_px, max_opening_px=args.max_opening_px,
        finger_radius_px=args.finger_radius_px, device=args.device,
    )  # fmt: skip
    serve_label(settings, args.host, args.port, open_browser=not args.no_browser)
    return 0


def assist_source(assist: str | None) -> str | None:
    """What ``--assist`` names: ``"geometric"``, a checkpoint file, or a shipped model's file
    (checked against its sha256); anything else is an error listing the choices."""
    from sgdn import pretrained

    if assist is None or assist == "geometric" or Path(assist).is_file():
        return assist
    if assist not in pretrained.REGISTRY:
        raise ValueError(
            f"--assist {assist!r}: expected 'geometric', a checkpoint file or a shipped "
            f"model ({', '.join(pretrained.available())})"
        )
    return str(pretrained.model_path(assist))
