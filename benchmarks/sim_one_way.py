"""Why a model does (not) win on one-way scenes: ``python benchmarks/sim_one_way.py --checkpoint CKPT``.

1. Do the scenes separate the directions? The oracle's grasp and the same grasp turned by pi,
   ``--num`` simulated trials each on ``--scenes one-way`` (the gap is the most a direction-aware
   detector can gain over ``flipped``).
2. Does the model find the direction? On ``--layouts`` one-way layouts, its best grasp is judged
   against the generator's own label at that pixel (a labelled direction within 30 degrees at a
   grasp pixel within 2 px: ``right``; only the opposite direction: ``flipped``; a grasp pixel
   but neither: ``other angle``; no grasp pixel near: ``off``), once on the generator's image
   (the images it trained on) and once on MuJoCo's render of the same layout (what the trials
   show it).

Prints both and writes ``--json OUT``. Conventions: pixels ``x`` = column, ``y`` = row; theta
counter-clockwise on screen towards the single finger.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import Counter

import numpy as np

from sgdn.sim.policies import OraclePolicy, Proposal, _pose


class TurnedOracle(OraclePolicy):
    """The oracle's grasp turned by pi (module level: worker processes unpickle it)."""

    name = "oracle turned by pi"

    def propose(self, observation, rng) -> Proposal:
        proposal = super().propose(observation, rng)
        if proposal.grasp is None:
            return proposal
        return _pose(proposal.grasp.flipped(), observation)


def judge(label, grasp, radius: int = 2, tolerance_deg: float = 30.0) -> str:
    """``right``, ``flipped``, ``other angle`` or ``off`` (module docstring)."""
    height, width = label.confidence.shape
    x, y = int(round(grasp.x)), int(round(grasp.y))
    rows = slice(max(0, y - radius), min(height, y + radius + 1))
    cols = slice(max(0, x - radius), min(width, x + radius + 1))
    near = label.confidence[rows, cols] > 0
    if not near.any():
        return "off"
    if label.any_angle[rows, cols][near].any():
        return "right"
    angles = label.angles[:, rows, cols][:, near]
    angles = angles[~np.isnan(angles)]

    def close(theta: float) -> bool:
        difference = np.abs((angles - theta + math.pi) % (2 * math.pi) - math.pi)
        return bool((difference < math.radians(tolerance_deg)).any())

    if close(grasp.theta):
        return "right"
    return "flipped" if close(grasp.theta + math.pi) else "other angle"


def directions(checkpoint: str, layouts: int, settings) -> dict:
    from sgdn.data.synth import generate_scene
    from sgdn.detect.detector import GraspDetector
    from sgdn.sim.runner import prepare_scene
    from sgdn.sim.scene import synth_config

    detector = GraspDetector.from_checkpoint(checkpoint)
    counts = {"generator image": Counter(), "mujoco render": Counter()}
    for index in range(layouts):
        world, observation, seed, _ = prepare_scene(index, settings)
        scene = generate_scene(seed, synth_config(settings))
        for name, image in (("generator image", scene.image), ("mujoco render", observation.rgb)):
            best = detector.detect(image).best
            counts[name]["no grasp" if best is None else judge(scene.label, best)] += 1
        world.close()
    return {name: dict(count) for name, count in counts.items()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--num", type=int, default=100, help="trials per oracle policy (100)")
    parser.add_argument("--layouts", type=int, default=60, help="layouts for the model (60)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    from sgdn.sim.runner import run_trials
    from sgdn.sim.settings import SimSettings

    settings = SimSettings().with_overrides(scene={"kind": "one-way"})
    report = {"checkpoint": args.checkpoint, "trials": {}}
    for policy in (OraclePolicy(settings), TurnedOracle(settings)):
        result = run_trials(policy, args.num, seed=0, settings=settings, workers=args.workers)
        report["trials"][policy.name] = {
            k: result[k] for k in ("success_rate", "ci95", "num_trials", "per_reason")
        }
        low, high = result["ci95"]
        print(f"one-way  {policy.name:<20} {100 * result['success_rate']:5.1f} % "
              f"[{100 * low:.1f}-{100 * high:.1f}]  {result['per_reason']}", flush=True)  # fmt: skip
    report["directions"] = directions(args.checkpoint, args.layouts, settings)
    for name, count in report["directions"].items():
        total = sum(count.values())
        shares = ", ".join(f"{k} {100 * v / total:.0f} %" for k, v in sorted(count.items()))
        print(f"model on {args.layouts} one-way layouts, {name}: {shares}")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(report, handle, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
