"""Ship a trained checkpoint as a named model of ``sgdn.pretrained``.

    python benchmarks/ship_model.py --checkpoint runs/tabletop-all/checkpoints/last.pt \
        --name tabletop-small --summary "Cornell + Jacquard samples + synthetic tabletop scenes"

Writes ``src/sgdn/pretrained/NAME.pt`` (weights as float16, :func:`sgdn.pretrained.
export_pretrained`) and its entry in ``registry.json`` (file, bytes, sha256, summary). The model
card ``src/sgdn/pretrained/NAME.md`` is written by hand: it holds the measured numbers.

``--confidence-sigma S``, ``--min-opening PX`` and ``--point-score P`` store another decoding in
the shipped config's ``detect`` section (``detect.sigma``: the smoothing of the
grasp-probability map; ``detect.min_opening_px``: the narrowest opening; ``detect.point_score``:
what grasp points are ranked by); the weights are unchanged. The checkpoint may be a shipped
model file itself, to re-ship it so. ``--folder DIR`` writes the model and its registry entry
there instead (a registry.json is started if the folder has none); ``--json OUT`` writes the
entry.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from sgdn.config import POINT_SCORES

FOLDER = Path(__file__).resolve().parents[1] / "src" / "sgdn" / "pretrained"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--name", required=True)
    parser.add_argument("--summary", required=True)
    parser.add_argument("--confidence-sigma", type=float, default=None)
    parser.add_argument("--min-opening", type=float, default=None, metavar="PX")
    parser.add_argument("--point-score", choices=POINT_SCORES, default=None)
    parser.add_argument("--folder", default=str(FOLDER), help="where shipped models live")
    parser.add_argument("--json", default=None, metavar="OUT", help="write the entry here")
    args = parser.parse_args()
    from sgdn.pretrained import export_pretrained

    file = f"{args.name}.pt"
    detect = {} if args.confidence_sigma is None else {"sigma": args.confidence_sigma}
    if args.min_opening is not None:
        detect["min_opening_px"] = args.min_opening
    if args.point_score is not None:
        detect["point_score"] = args.point_score
    folder = Path(args.folder)
    info = export_pretrained(args.checkpoint, folder / file, detect=detect)
    registry_path = folder / "registry.json"
    registry = json.loads(registry_path.read_text()) if registry_path.is_file() else {}
    registry[args.name] = {"file": file, **info, "summary": args.summary}
    registry_path.write_text(json.dumps(registry, indent=2, sort_keys=True) + "\n")
    print(f"{args.name}: {folder / file}, {info['bytes'] / 2**20:.2f} MiB, sha256 {info['sha256']}")
    if args.json:
        Path(args.json).write_text(json.dumps({args.name: registry[args.name]}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
