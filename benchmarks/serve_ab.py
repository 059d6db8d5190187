"""A/B of service settings or code: ``python benchmarks/serve_ab.py --checkpoint CKPT --a "" --b
"--lanes 1"``.

The machine's speed drifts by up to 2x within minutes, so two services run one after another
compare badly. Here every variant is started once (``--a``, ``--b``, ...: ``sgdn serve`` flags;
``--env-b KEY=VALUE``: its environment, e.g. ``PYTHONPATH=/path/to/other/checkout/src`` to
serve another version of the code), and each round sends one level (``--concurrency``, 10 %
malformed requests and 2 % clients that give up, as ``load_serve.py`` does) to each in turn,
in alternating order, after measuring the in-process detector's batch-8 throughput from the
same PNG bytes (the reference of the throughput goal). At concurrency 1 the reference is also
timed right after each request (paired p95). Prints a line a round and the means; ``--json
OUT`` writes every figure.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import time
from pathlib import Path

import httpx
from load_serve import decode, in_process, load_images, load_reference, machine, one_level

from sgdn.serve.process import start_server, stop_server

CHOICES = ("threads", "lone_threads", "lanes", "lone_threads_measured_ms",
           "lanes_measured_images_per_s")  # fmt: skip


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds of a process so far."""
    fields = Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def start(checkpoint: str, flags: str, env: dict[str, str]):
    saved = dict(os.environ)
    os.environ.update(env)
    try:
        return start_server(checkpoint, *flags.split(), timeout=300, quiet=True)
    finally:
        os.environ.clear()
        os.environ.update(saved)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    for name in "abcd":
        parser.add_argument(f"--{name}", default=None, help=f"sgdn serve flags of variant {name}")
        parser.add_argument(f"--env-{name}", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--concurrency", type=int, default=32)
    parser.add_argument("--rounds", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=12.0, help="per level and variant")
    parser.add_argument("--max-batch", type=int, default=8, help="the reference's batch (8)")
    parser.add_argument("--warmup", type=float, default=4.0, help="seconds a variant first (4)")
    parser.add_argument("--json", dest="json_out")
    args = parser.parse_args(argv)
    variants = {
        name: (getattr(args, name), dict(kv.split("=", 1) for kv in getattr(args, f"env_{name}")))
        for name in "abcd"
        if getattr(args, name) is not None
    }
    if len(variants) < 2:
        parser.error("give at least --a and --b (flags; an empty string for the defaults)")
    payloads, arrays, kind = load_images()
    print(f"machine: {machine()}; images: {kind}; concurrency {args.concurrency}, "
          f"{args.rounds} rounds of {args.seconds:g} s a variant")  # fmt: skip
    servers = {name: start(args.checkpoint, flags, env) for name, (flags, env) in variants.items()}
    chosen = {}  # what each service chose at start-up (threads, lanes, decoding)
    for name, (_, url) in servers.items():
        model = httpx.get(f"{url}/v1/model").json()
        chosen[name] = {key: model.get(key) for key in CHOICES}
        print(f"{name}: " + ", ".join(f"{k} {v}" for k, v in chosen[name].items()))
    detector = load_reference(args.checkpoint, arrays, "auto")
    rounds = []
    try:
        for _, url in servers.values():  # warm-up at the level itself
            asyncio.run(one_level(url, payloads, args.concurrency, args.warmup, 0.0, 0.0, 0))
        for index in range(args.rounds):
            reference = in_process(detector, arrays, payloads, args.max_batch, repeats=10)
            rate = reference[f"png_batch_{args.max_batch}_images_per_s"]
            order = list(servers) if index % 2 == 0 else list(servers)[::-1]
            row = {"reference_images_per_s": rate, "variants": {}}
            for name in order:
                process, url = servers[name]
                paired = (lambda p: detector.detect(decode(p))) if args.concurrency == 1 else None
                used, started = cpu_seconds(process.pid), time.perf_counter()
                level = asyncio.run(one_level(url, payloads, args.concurrency, args.seconds,
                                              0.10, 0.02, index + 1, paired))  # fmt: skip
                level["server_cpu_percent"] = (
                    100 * (cpu_seconds(process.pid) - used) / (time.perf_counter() - started)
                )
                level["vs_reference"] = level["requests_per_s"] / rate
                if paired is not None:
                    level["p95_vs_paired"] = (
                        level["latency_ms"]["p95"] / level["paired_reference_ms"]["p95"]
                    )
                row["variants"][name] = level
            rounds.append(row)
            print(f"round {index}: reference {rate:.1f} images/s | " + " | ".join(
                f"{name} {v['requests_per_s']:.1f} req/s ({v['vs_reference']:.2f}), p95 "
                f"{v['latency_ms']['p95']:.1f} ms" + (f" ({v['p95_vs_paired']:.2f} of paired)"
                if "p95_vs_paired" in v else "") + f", server CPU {v['server_cpu_percent']:.0f} %"
                for name, v in row["variants"].items()), flush=True)  # fmt: skip
    finally:
        for process, _ in servers.values():
            stop_server(process)
    summary = {}
    for name in servers:
        levels = [row["variants"][name] for row in rounds]
        summary[name] = {
            "flags": variants[name][0], "env": variants[name][1], "chosen": chosen[name],
            "requests_per_s": statistics.mean(v["requests_per_s"] for v in levels),
            "vs_reference": statistics.mean(v["vs_reference"] for v in levels),
            "p95_ms": statistics.mean(v["latency_ms"]["p95"] for v in levels),
            "total_5xx": sum(v["server_errors_5xx"] for v in levels),
            "total_lost": sum(v["lost"] for v in levels),
        }  # fmt: skip
        if args.concurrency == 1:
            summary[name]["p95_vs_paired"] = statistics.mean(v["p95_vs_paired"] for v in levels)
        print(f"{name} ({variants[name][0]!r}, env {variants[name][1]}): " + ", ".join(
            f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
            for k, v in summary[name].items() if k not in ("flags", "env", "chosen")))  # fmt: skip
    if args.json_out:
        report = {"machine": machine(), "images": kind, "settings": vars(args),
                  "rounds": rounds, "summary": summary}  # fmt: skip
        Path(args.json_out).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
