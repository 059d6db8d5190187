"""Simulated grasp success of the demo model against its baselines (issue 9's goals).

    .venv/bin/python benchmarks/sim_success.py --checkpoint demo_out/checkpoint.pt [--num 100]
        [--seed 0] [--workers 2] [--json OUT] [--opening fingers|depth|network]
        [--candidates N] [--direction-floor P]

Measures, with the default settings of :mod:`sgdn.sim.settings` and the three-finger gripper:
the oracle on single-object scenes; the model, its flipped grasp, the symmetric policy and
the symmetric policy checked against depth on one-way scenes; the model and the oracle on all
scenes, whose model run is also the timing of ``--num`` trials with ``--workers`` processes.
Prints every rate with its 95 % interval, the goals, the machine (CPU, cores, load before and
after), library versions and settings.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

RUNS = [  # (scenes, policy)
    ("single", "oracle"),
    ("one-way", "model"),
    ("one-way", "flipped"),
    ("one-way", "symmetric"),
    ("one-way", "symmetric-checked"),
    ("all", "model"),
    ("all", "oracle"),
]


def machine() -> dict:
    import mujoco
    import torch

    cpu = platform.processor()
    try:
        with open("/proc/cpuinfo") as handle:
            names = [
                line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")
            ]
        cpu = names[0] if names else cpu
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "load_average": os.getloadavg(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "mujoco": mujoco.__version__,
        "MUJOCO_GL": os.environ.get("MUJOCO_GL"),
        "device": "cpu",
    }


def main() -> None:
    from sgdn.detect.opening import OPENINGS
    from sgdn.sim.policies import MODEL_POLICIES
    from sgdn.sim.runner import run_trials
    from sgdn.sim.settings import SimSettings

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default="demo_out/checkpoint.pt")
    parser.add_argument("--num", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None)
    parser.add_argument(
        "--opening", choices=OPENINGS, default=None,
        help="how the model policies' detector reads openings (default: the detector's)",
    )  # fmt: skip
    parser.add_argument(
        "--candidates", type=int, default=None,
        help="peaks the model policies check for clear fingertips (default: sgdn sim's, 10)",
    )  # fmt: skip
    parser.add_argument(
        "--direction-floor", type=float, default=None,
        help="a checked peak's directions: the classes more probable than this (default: the "
        "detector's, 0.05; 0.5: the likely ones alone)",
    )  # fmt: skip
    args = parser.parse_args()
    before = machine()
    rates, results = {}, {}
    for scenes, policy in RUNS:
        settings = SimSettings().with_overrides(scene={"kind": scenes})
        checkpoint = args.checkpoint if policy in MODEL_POLICIES else None
        summary = run_trials(
            policy, args.num, args.seed, settings, args.workers, checkpoint,
            opening=args.opening, candidates=args.candidates,
            direction_floor=args.direction_floor,
        )  # fmt: skip
        low, high = summary["ci95"]
        rates[(scenes, policy)] = summary["success_rate"]
        results[f"{scenes}/{policy}"] = {
            k: summary[k]
            for k in ("success_rate", "ci95", "num_trials", "per_reason", "wall_seconds")
        }
        print(
            f"{scenes:<8} {policy:<17} {100 * summary['success_rate']:5.1f} % "
            f"[{100 * low:.1f}-{100 * high:.1f}]  {summary['wall_seconds']:5.1f} s  "
            f"{ {k: v for k, v in summary['per_reason'].items() if v} }",
            flush=True,
        )
    goals = {
        "oracle >= 90 % on single-object scenes": rates[("single", "oracle")] >= 0.9,
        "one-way: model >= flipped + 30 points": rates[("one-way", "model")]
        - rates[("one-way", "flipped")]
        >= 0.3,
        "one-way: model >= symmetric + 15 points": rates[("one-way", "model")]
        - rates[("one-way", "symmetric")]
        >= 0.15,
        "one-way: model >= symmetric-checked + 10 points": rates[("one-way", "model")]
        - rates[("one-way", "symmetric-checked")]
        >= 0.1,
        "all: model within 10 points of the oracle": rates[("all", "oracle")]
        - rates[("all", "model")]
        <= 0.1,
        f"{args.num} trials <= 60 s with {args.workers} workers": results["all/model"][
            "wall_seconds"
        ]
        <= 60,
    }
    for goal, met in goals.items():
        print(f"{'met    ' if met else 'NOT met'}  {goal}")
    after = machine()
    report = {
        "checkpoint": args.checkpoint,
        "num": args.num,
        "seed": args.seed,
        "workers": args.workers,
        "opening": args.opening or "the detector's default",
        "candidates": args.candidates or "sgdn sim's default",
        "direction_floor": (
            "the detector's default" if args.direction_floor is None else args.direction_floor
        ),
        "results": results,
        "goals": goals,
        "machine_before": before,
        "load_average_after": after["load_average"],
        "settings": SimSettings().as_dict(),
    }
    print(json.dumps({k: report[k] for k in ("machine_before", "load_average_after")}, indent=1))
    print("settings:", json.dumps(report["settings"]))
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(report, handle, indent=1)


if __name__ == "__main__":
    started = time.time()
    main()
    print(f"benchmark took {time.time() - started:.0f} s")
