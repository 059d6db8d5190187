"""``sgdn train``: train SGDN from an experiment config into a run directory.

Examples::

    sgdn train --config configs/cpu_small.yaml --data cornell:/data/cornell --out runs/small
    sgdn train --config configs/sgdn_resnet101_k120.yaml --data cornell:/data/cornell \
        train.epochs=300 train.lr=2e-4
    sgdn train --resume runs/small                      # continue an interrupted run
    torchrun --nproc_per_node 4 -m sgdn train --config ...   # several GPUs (DDP)
"""

from __future__ import annotations

import argparse
import errno
import sys
import time
from pathlib import Path

NAME = "train"
HELP = "Train SGDN from a YAML experiment config (overrides: section.field=value)."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", help="experiment YAML (configs/*.yaml)")
    parser.add_argument("--data", help="dataset spec FORMAT:PATH (sets data.spec)")
    parser.add_argument(
        "--split",
        choices=["image-wise", "object-wise", "none"],
        help="held-out split (data.split; none: train and validate on every image)",
    )
    parser.add_argument("--out", help="run directory (default runs/<name>-<date-time>)")
    parser.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR")
    parser.add_argument(
        "--pretrained",
        choices=["imagenet", "efficientnet-lite0", "none"],
        help="backbone init (model.pretrained)",
    )
    parser.add_argument(
        "--backbone-weights", metavar="FILE", help="local backbone state dict (offline)"
    )
    parser.add_argument(
        "--init-weights", metavar="CKPT",
        help="start from this checkpoint's network (same architecture), e.g. synthetic "
        "pretraining then real fine-tuning, or from a shipped model by name (tabletop-small: "
        "configs/tabletop_small.yaml starts from it) to fine-tune it on one's own photos "
        "(model.init_weights; null: none)",
    )  # fmt: skip
    parser.add_argument("--no-progress", action="store_true", help="no progress bars")
    parser.add_argument(
        "--overwrite", action="store_true",
        help="train into a run directory that holds a run, deleting its outputs first",
    )  # fmt: skip
    parser.add_argument(
        "overrides", nargs="*", metavar="section.field=value", help="config overrides"
    )


def resolve_config(args: argparse.Namespace):
    """The experiment config of the command line (file, then flags, then overrides)."""
    from sgdn.config import load_config

    path = args.config
    if path is None and args.resume:
        path = Path(args.resume) / "config.yaml"
    if path is None:
        raise ValueError("pass --config FILE (e.g. configs/cpu_small.yaml) or --resume RUN_DIR")
    overrides = []
    if args.data:
        overrides.append(f"data.spec={args.data}")
    if args.split:
        overrides.append(f"data.split={args.split}")
    if args.pretrained:
        overrides.append(
            f"model.pretrained={'null' if args.pretrained == 'none' else args.pretrained}"
        )
    if args.backbone_weights:
        overrides.append(f"model.backbone_weights={args.backbone_weights}")
    if args.init_weights:
        overrides.append(f"model.init_weights={args.init_weights}")
    return load_config(path, overrides + list(args.overrides))


def _kept(out: Path) -> str:
    """What a full disk left of the run ``out``, and how to go on."""
    last = out / "checkpoints" / "last.pt"
    if last.is_file():
        return f"{last} (the last complete checkpoint) is kept: free space, then sgdn train --resume {out}"
    return "no checkpoint was complete yet: free space and start again"


def run(args: argparse.Namespace) -> int:
    from sgdn.train import fit
    from sgdn.train.trainer import describe_run

    cfg = resolve_config(args)
    out = args.resume or args.out or f"runs/{cfg.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    if args.resume and not (Path(out) / "checkpoints" / "last.pt").is_file():
        raise FileNotFoundError(f"--resume {out}: no checkpoints/last.pt in that directory")
    if args.resume and args.overwrite:
        raise ValueError("--resume continues a run and --overwrite deletes it: pass one of them")
    try:
        summary = fit(
            cfg, out, resume=bool(args.resume), progress=not args.no_progress,
            overwrite=args.overwrite,
        )  # fmt: skip
    except KeyboardInterrupt:
        print(f"interrupted; resume with: sgdn train --resume {out}", file=sys.stderr)
        raise
    except OSError as error:
        if error.errno == errno.ENOSPC:
            print(f"sgdn train: error: {error}; {_kept(Path(out))}", file=sys.stderr)
            return 1
        raise
    if summary["rank"] == 0:
        print(describe_run(summary, cfg, out))
    return 0
