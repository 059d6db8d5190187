"""Trial records into a summary (success rate with its 95 % interval, failures by reason,
results by object kind) and the summary into text."""

from __future__ import annotations

import math
from collections import Counter

from sgdn.sim.trial import REASONS


def wilson_interval(successes: int, trials: int, z: float = 1.96) -> tuple[float, float]:
    """The Wilson score interval of a success rate (95 % for ``z = 1.96``); ``(0, 1)`` for
    no trials. Unlike ``p +- z * sqrt(p (1 - p) / n)`` it stays inside [0, 1] near 0 % and 100 %."""
    if trials <= 0:
        return (0.0, 1.0)
    p = successes / trials
    denominator = 1 + z**2 / trials
    centre = (p + z**2 / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z**2 / (4 * trials**2)) / denominator
    return (max(0.0, centre - half), min(1.0, centre + half))


def summarize(records: list[dict], meta: dict) -> dict:
    """The report of a run: ``success_rate``, ``ci95``, ``num_trials``, ``num_successes``,
    ``per_reason`` (every failure reason, 0 included), ``per_kind`` (trials, successes and
    rate per object kind), ``max_object_speed``, ``per_trial`` and ``meta``'s keys."""
    num = len(records)
    successes = sum(r["outcome"] == "success" for r in records)
    reasons = Counter(r["reason"] for r in records if r["reason"])
    kinds: dict[str, dict] = {}
    for record in records:
        entry = kinds.setdefault(record["object_kind"], {"trials": 0, "successes": 0})
        entry["trials"] += 1
        entry["successes"] += record["outcome"] == "success"
    for entry in kinds.values():
        entry["success_rate"] = entry["successes"] / entry["trials"]
    return {
        **meta,
        "success_rate": successes / num if num else 0.0,
        "ci95": list(wilson_interval(successes, num)),
        "num_trials": num,
        "num_successes": successes,
        "per_reason": {reason: reasons.get(reason, 0) for reason in REASONS},
        "per_kind": dict(sorted(kinds.items())),
        "max_object_speed": max((r["max_object_speed"] for r in records), default=0.0),
        "per_trial": records,
    }


def format_summary(summary: dict) -> str:
    """Human-readable lines: the headline rate and interval, then reasons and kinds."""
    low, high = summary["ci95"]
    lines = [
        f"policy {summary['policy']}, gripper {summary['gripper']}, scenes {summary['scenes']}, "
        f"{summary['num_trials']} trials (seed {summary['seed']}), {summary['workers']} "
        f"worker(s), {summary['wall_seconds']:.1f} s"
        + (f", openings {summary['opening']}" if summary.get("opening") else "")
        + (f", {summary['candidates']} candidates" if summary.get("candidates") else "")
        + (
            f" (directions above {summary['direction_floor']:g})"
            if summary.get("candidates", 1) > 1 and "direction_floor" in summary
            else ""
        ),
        f"success rate {100 * summary['success_rate']:.1f} % "
        f"({summary['num_successes']}/{summary['num_trials']}), "
        f"95 % interval {100 * low:.1f}-{100 * high:.1f} %",
        "failures by reason:",
    ]
    lines += [f"  {reason:<28} {count}" for reason, count in summary["per_reason"].items()]
    lines.append("by object kind (successes/trials):")
    lines += [
        f"  {kind:<8} {e['successes']}/{e['trials']} ({100 * e['success_rate']:.0f} %)"
        for kind, e in summary["per_kind"].items()
    ]
    return "\n".join(lines)
