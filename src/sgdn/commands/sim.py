"""``sgdn sim``: simulated grasp trials (MuJoCo) of a policy with a simulated gripper.

Prints the success rate with its 95 % interval, the failures by reason and the results by
object kind; ``--json OUT`` writes the whole report (``success_rate``, ``num_trials``,
``per_trial``, ``settings``, ...), ``--video DIR`` videos of a few trials and a contact sheet.
"""

from __future__ import annotations

import argparse
import sys

from sgdn.commands._options import add_detect_arguments, checkpoint_path
from sgdn.sim.settings import GRIPPER_KINDS, POLICIES, SCENE_KINDS

NAME = "sim"
HELP = "Simulated grasp trials (MuJoCo): success rate of a policy with a simulated gripper."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", choices=POLICIES, default="model", help="default: model")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--checkpoint", default=None, help="model checkpoint (model policies)")
    source.add_argument(
        "--model", default=None, metavar="NAME", help="a model shipped with sgdn (model policies)"
    )
    parser.add_argument("--num", type=int, default=100, help="number of trials (100)")
    parser.add_argument("--seed", type=int, default=0, help="trial i uses scene_seed(seed, i)")
    parser.add_argument("--gripper", choices=GRIPPER_KINDS, default="three-finger")
    parser.add_argument(
        "--scenes", choices=SCENE_KINDS, default="all", help="all (default), one-way, single"
    )
    parser.add_argument("--workers", type=int, default=1, help="worker processes (1)")
    parser.add_argument("--json", default=None, metavar="OUT", help="write the report here")
    parser.add_argument("--video", default=None, metavar="DIR", help="videos + contact sheet")
    # model policies only; the clearance is the simulated gripper's margin, not a flag here
    add_detect_arguments(
        parser, only=("opening", "candidates", "direction_floor"), defaults={"candidates": 10}
    )


def run(args: argparse.Namespace) -> int:
    from sgdn.io import atomic_write_json, check_writable, check_writable_folder
    from sgdn.sim.backend import RenderingUnavailable
    from sgdn.sim.report import format_summary
    from sgdn.sim.runner import run_trials
    from sgdn.sim.settings import SimSettings

    if args.json:
        check_writable(args.json)  # before the trials, not after them
    if args.video:
        check_writable_folder(args.video)
    settings = SimSettings().with_overrides(
        gripper={"kind": args.gripper}, scene={"kind": args.scenes}
    )
    try:
        summary = run_trials(
            args.policy,
            args.num,
            seed=args.seed,
            settings=settings,
            workers=args.workers,
            checkpoint=checkpoint_path(args),
            video_dir=args.video,
            opening=args.opening,
            candidates=args.candidates,
            direction_floor=args.direction_floor,
        )
    except RenderingUnavailable as error:
        print(f"sgdn sim: error: {error}", file=sys.stderr)
        return 2
    print(format_summary(summary))
    if args.json:
        atomic_write_json(args.json, summary)
        print(f"wrote {args.json}")
    if args.video:
        print(f"wrote videos and contact_sheet.png to {args.video}")
    return 0
