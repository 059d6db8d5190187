"""Load test of the grasp service: ``python benchmarks/load_serve.py --checkpoint CKPT``.

1. measures the in-process ``GraspDetector`` on the same images: latency at batch 1 and
   throughput batched (the service's ``--max-batch`` and 32), the references of the goals;
2. starts ``sgdn serve`` on a free port and, for each concurrency level (1 / 8 / 32 by default),
   sends real images for ``--seconds``: a share of malformed requests (``--malformed``, expected
   4xx) and of clients that give up mid-request (``--disconnect``) are interleaved;
3. reports requests/s, p50 / p95 / p99 latency of the good requests, answers by status, lost
   requests (good requests without a 200), and the server's resident memory before and after
   (growth counted from after a warm-up at the largest concurrency).

The in-process references are given twice: from decoded arrays (the network and its pre- and
post-processing) and from the same PNG bytes the service receives (PNG decoding included); they
are measured before the levels and again after them (the machine's speed drifts over minutes),
and the ratios use the mean of the two. At concurrency 1 the reference from PNG is also timed
right after each good request, on the same image (``paired_reference_ms``): both are measured
over the same seconds, and the p95 goal is read against it.
The load generator runs on the same machine as the server and takes part of its cores.

Images: the Cornell samples (``../shared/data/cornell-samples``) when present, else synthetic
scenes. Prints what it measured, on which machine and load; ``--json OUT`` writes it all.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import random
import signal
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CORNELL = ROOT.parent / "shared" / "data" / "cornell-samples"


def load_images(limit: int = 16) -> tuple[list[bytes], list[np.ndarray], str]:
    """PNG payloads and their RGB arrays (real photos when available)."""
    import cv2

    paths = sorted(CORNELL.rglob("pcd*r.png"))[:limit]
    if paths:
        payloads = [p.read_bytes() for p in paths]
        return (
            payloads,
            [cv2.imread(str(p))[:, :, ::-1].copy() for p in paths],
            f"{len(paths)} Cornell photos",
        )
    from sgdn.data.synth import SynthConfig, SynthDataset

    scenes = SynthDataset(limit, 99, SynthConfig(image_size=128))
    arrays = [scenes[i].image for i in range(limit)]
    payloads = [cv2.imencode(".png", a[:, :, ::-1])[1].tobytes() for a in arrays]
    return payloads, arrays, f"{limit} synthetic 128 px scenes"


def _latency_ms(detect, items: list, repeats: int) -> dict:
    """p50 / p95 milliseconds of ``detect(item)``, one item at a time."""
    times = []
    for i in range(repeats):
        start = time.perf_counter()
        detect(items[i % len(items)])
        times.append(time.perf_counter() - start)
    return {q: 1000 * float(np.percentile(times, int(q[1:]))) for q in ("p50", "p95")}


def _images_per_s(detect, items: list, batch: int) -> float:
    """Images per second of ``detect(list of batch items)``, after one warm-up batch."""
    chunk = [items[i % len(items)] for i in range(batch)]
    detect(chunk)
    rounds = max(2, 64 // batch)
    start = time.perf_counter()
    for _ in range(rounds):
        detect(chunk)
    return rounds * batch / (time.perf_counter() - start)


def load_reference(checkpoint: str, images: list[np.ndarray], dtype: str):
    """The in-process detector (torch's default threads), warmed up."""
    from sgdn.detect.detector import GraspDetector

    detector = GraspDetector.from_checkpoint(checkpoint, device="cpu", dtype=dtype)
    for image in images[:3]:
        detector.detect(image)
    return detector


def decode(payload: bytes) -> np.ndarray:
    import cv2

    bgr = cv2.imdecode(np.frombuffer(payload, np.uint8), cv2.IMREAD_COLOR)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)  # as the service does


def in_process(detector, images: list[np.ndarray], payloads: list[bytes], max_batch: int,
               repeats: int = 20) -> dict:  # fmt: skip
    """The in-process detector's batch-1 latency and batched throughput on the images: from
    decoded arrays, and from the same PNG bytes the service gets (``png_*``: decoding
    included, as ``GraspDetector.detect(path)`` does it)."""
    import torch

    def from_png(batch):
        return detector.detect([decode(payload) for payload in batch])

    result = {"latency_ms": _latency_ms(detector.detect, images, repeats),
              "threads": torch.get_num_threads(), "dtype": detector.dtype}  # fmt: skip
    for batch in sorted({max_batch, 32}):
        result[f"batch_{batch}_images_per_s"] = _images_per_s(detector.detect, images, batch)
    result["png_latency_ms"] = _latency_ms(lambda p: detector.detect(decode(p)), payloads, repeats)
    result[f"png_batch_{max_batch}_images_per_s"] = _images_per_s(from_png, payloads, max_batch)
    return result


def resident_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def start_server(checkpoint: str, max_batch: int, max_wait_ms: float, dtype: str, threads=None,
                 http: str = "auto", loop: str = "auto", more: str = ""):  # fmt: skip
    from sgdn.serve.process import start_server as start

    flags = ["--max-batch", str(max_batch), "--max-wait-ms", str(max_wait_ms), "--dtype", dtype,
             "--http", http, "--loop", loop, *more.split()]  # fmt: skip
    if threads is not None:
        flags += ["--threads", str(threads)]
    return start(checkpoint, *flags, timeout=300, quiet=True)


MALFORMED = [
    {"files": {"image": ("a.png", b"not an image", "image/png")}},
    {"files": {"image": ("a.png", b"\x89PNG\r\n\x1a\n" + b"\0" * 64, "image/png")}},
    {"json": {"image": "%%% not base64"}},
    {"content": b"plain text", "headers": {"content-type": "text/plain"}},
    {"data": {"colour": "red"}},
]


PAIR_GAP_S = 0.02  # after a paired reference detection: this process's OpenMP threads spin
# for a while after parallel work (torch's default), and would take cores from the next request


async def one_level(url: str, payloads: list[bytes], concurrency: int, seconds: float,
                    malformed: float, disconnect: float, seed: int, paired=None) -> dict:  # fmt: skip
    """One concurrency level. ``paired`` (at concurrency 1): a reference ``detect(payload)``
    timed right after each good request on the same image, so that the service and the
    in-process detector are compared over the same seconds (``paired_reference_ms``)."""
    import httpx

    rng = random.Random(seed)
    latencies: list[float] = []
    statuses: dict[str, int] = {}
    counts = {"good_sent": 0, "good_ok": 0, "malformed_sent": 0, "malformed_4xx": 0,
              "disconnects": 0, "transport_errors": 0, "paired_s": 0.0}  # fmt: skip
    reference: list[float] = []
    inside: list[dict] = []  # the answers' timing_ms: where the server spent its time
    deadline = time.perf_counter() + seconds
    limits = httpx.Limits(
        max_connections=concurrency + 4, max_keepalive_connections=concurrency + 4
    )

    async def worker(client: httpx.AsyncClient) -> None:
        while time.perf_counter() < deadline:
            draw = rng.random()
            if draw < malformed:
                kwargs = rng.choice(MALFORMED)
                counts["malformed_sent"] += 1
                response = await client.post(f"{url}/v1/detect", **kwargs)
                statuses[str(response.status_code)] = statuses.get(str(response.status_code), 0) + 1
                counts["malformed_4xx"] += 400 <= response.status_code < 500
                continue
            payload = rng.choice(payloads)
            files = {"image": ("a.png", payload, "image/png")}
            if draw < malformed + disconnect:  # a client that gives up before the answer
                counts["disconnects"] += 1
                try:
                    await asyncio.wait_for(client.post(f"{url}/v1/detect", files=files), 0.005)
                except (TimeoutError, httpx.HTTPError):
                    pass
                continue
            counts["good_sent"] += 1
            start = time.perf_counter()
            try:
                response = await client.post(f"{url}/v1/detect", files=files)
            except httpx.HTTPError:
                counts["transport_errors"] += 1
                continue
            statuses[str(response.status_code)] = statuses.get(str(response.status_code), 0) + 1
            if response.status_code == 200:
                counts["good_ok"] += 1
                latencies.append(time.perf_counter() - start)
                inside.append(response.json()["timing_ms"])
                if paired is not None:
                    start = time.perf_counter()
                    paired(payload)
                    reference.append(time.perf_counter() - start)
                    await asyncio.sleep(PAIR_GAP_S)
                    counts["paired_s"] += time.perf_counter() - start

    async with httpx.AsyncClient(timeout=120, limits=limits) as client:
        started = time.perf_counter()
        await asyncio.gather(*(worker(client) for _ in range(concurrency)))
        elapsed = time.perf_counter() - started
    result = {
        "concurrency": concurrency,
        "seconds": elapsed,
        "requests_per_s": counts["good_ok"] / (elapsed - counts["paired_s"]),  # service time
        "latency_ms": _percentiles(latencies),
        "statuses": statuses,
        "lost": counts["good_sent"] - counts["good_ok"],
        "server_errors_5xx": sum(n for s, n in statuses.items() if s.startswith("5")),
        **counts,
    }
    result["server_ms_p50"] = {
        key: float(np.median([t.get(key, np.nan) for t in inside])) if inside else float("nan")
        for key in ("total", "read", "decode", "queue", "batch", "batch_size")
    }  # fmt: skip
    if paired is not None:
        result["paired_reference_ms"] = _percentiles(reference)
    return result


def _percentiles(seconds: list[float]) -> dict:
    ms = 1000 * np.array(seconds) if seconds else np.array([np.nan])
    return {q: float(np.percentile(ms, int(q[1:]))) for q in ("p50", "p95", "p99")}


def machine() -> dict:
    cpu = "unknown"
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    return {"cpu": cpu, "cores": os.cpu_count(), "load_average": os.getloadavg()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", required=True)
    parser.add_argument("--seconds", type=float, default=40.0, help="per concurrency level (40)")
    parser.add_argument("--concurrency", default="1,8,32")
    parser.add_argument("--malformed", type=float, default=0.10, help="share of bad requests")
    parser.add_argument("--disconnect", type=float, default=0.02, help="share of clients giving up")
    parser.add_argument("--max-batch", type=int, default=8)
    parser.add_argument("--max-wait-ms", type=float, default=5.0)
    parser.add_argument("--threads", type=int, default=None, help="the service's --threads")
    parser.add_argument(
        "--dtype", default="auto", help="the service's and the reference's precision"
    )
    parser.add_argument("--http", default="auto", help="the service's --http (HTTP parser)")
    parser.add_argument("--loop", default="auto", help="the service's --loop (event loop)")
    parser.add_argument(
        "--server-args", default="", help="more flags for sgdn serve: --server-args='--flag value'"
    )
    parser.add_argument(
        "--warmup", type=float, default=5.0, help="seconds at the largest concurrency first (5)"
    )
    parser.add_argument("--json", dest="json_out")
    args = parser.parse_args(argv)
    levels = [int(c) for c in args.concurrency.split(",")]
    payloads, arrays, kind = load_images()
    print(f"machine: {machine()}; images: {kind}")
    detector = load_reference(args.checkpoint, arrays, args.dtype)
    reference = in_process(detector, arrays, payloads, args.max_batch)
    print(f"in process: batch 1 p50 {reference['latency_ms']['p50']:.1f} ms, p95 "
          f"{reference['latency_ms']['p95']:.1f} ms (from PNG: p50 "
          f"{reference['png_latency_ms']['p50']:.1f}, p95 {reference['png_latency_ms']['p95']:.1f}); "
          + ", ".join(f"{k} {v:.1f}" for k, v in reference.items() if k.endswith("per_s")))  # fmt: skip
    process, url = start_server(args.checkpoint, args.max_batch, args.max_wait_ms, args.dtype,
                                args.threads, args.http, args.loop, args.server_args)  # fmt: skip
    try:
        import httpx

        served = httpx.get(f"{url}/v1/model").json()  # threads chosen, precision, batching
        print("service: " + ", ".join(f"{k} {served.get(k)}" for k in (
            "dtype", "threads", "threads_measured_ms", "lone_threads", "lone_threads_measured_ms",
            "lanes", "lanes_measured_images_per_s", "omp_wait_policy", "max_batch", "http",
            "loop")))  # fmt: skip
        memory_before = resident_mb(process.pid)
        # warm up at the largest concurrency: the working set of full batches is allocated
        # once, before "warm" is read, so growth after it is what the run itself adds
        asyncio.run(one_level(url, payloads, max(levels), args.warmup, 0.0, 0.0, 0))
        memory_warm = resident_mb(process.pid)
        levels_out = []
        for index, level in enumerate(levels):
            paired = (lambda p: detector.detect(decode(p))) if level == 1 else None
            result = asyncio.run(one_level(url, payloads, level, args.seconds, args.malformed,
                                           args.disconnect, index + 1, paired))  # fmt: skip
            result["server_memory_mb"] = resident_mb(process.pid)
            levels_out.append(result)
            print(f"concurrency {level:>3}: {result['requests_per_s']:6.1f} req/s, p50 "
                  f"{result['latency_ms']['p50']:7.1f} ms, p95 {result['latency_ms']['p95']:7.1f}, "
                  f"p99 {result['latency_ms']['p99']:7.1f}; statuses {result['statuses']}; lost "
                  f"{result['lost']}; 5xx {result['server_errors_5xx']}; memory "
                  f"{result['server_memory_mb']:.0f} MB; in the server (p50) "
                  + ", ".join(f"{k} {v:.1f}" for k, v in result["server_ms_p50"].items()))  # fmt: skip
        memory_after = resident_mb(process.pid)
        alive = process.poll() is None
        # the reference again (the server idle): the machine's speed drifts over minutes
        after = in_process(detector, arrays, payloads, args.max_batch)
    finally:
        process.send_signal(signal.SIGTERM)
        process.wait(timeout=60)
    growth = (memory_after - memory_warm) / memory_warm
    top = max(levels)
    top_rate = next(r["requests_per_s"] for r in levels_out if r["concurrency"] == top)
    c1 = next((r for r in levels_out if r["concurrency"] == 1), None)
    p95_c1 = c1["latency_ms"]["p95"] if c1 else float("nan")
    paired_p95 = c1["paired_reference_ms"]["p95"] if c1 else float("nan")

    def mean(*keys):  # of the reference before and after the levels
        values = []
        for figures in (reference, after):
            for key in keys:
                figures = figures[key]
            values.append(figures)
        return sum(values) / 2

    summary = {
        "throughput_vs_in_process": top_rate / mean(f"batch_{args.max_batch}_images_per_s"),
        "throughput_vs_in_process_png": top_rate / mean(f"png_batch_{args.max_batch}_images_per_s"),
        "p95_vs_in_process_at_concurrency_1": p95_c1 / mean("latency_ms", "p95"),
        "p95_vs_in_process_png_at_concurrency_1": p95_c1 / mean("png_latency_ms", "p95"),
        "p95_vs_paired_png_at_concurrency_1": p95_c1 / paired_p95,
        "reference": "the mean of the in-process figures before and after the levels",
        "memory_growth": growth,
        "server_alive": alive,
        "total_5xx": sum(r["server_errors_5xx"] for r in levels_out),
        "total_lost": sum(r["lost"] for r in levels_out),
    }  # fmt: skip
    print(f"in process after: batch 1 p95 {after['latency_ms']['p95']:.1f} ms (from PNG "
          f"{after['png_latency_ms']['p95']:.1f}); " + ", ".join(
              f"{k} {v:.1f}" for k, v in after.items() if k.endswith("per_s")))  # fmt: skip
    print(f"memory: {memory_before:.0f} MB at start, {memory_warm:.0f} MB warm, {memory_after:.0f} MB "
          f"after ({100 * growth:+.1f} %); server alive: {alive}")  # fmt: skip
    print(f"throughput at concurrency {top} / in-process batch {args.max_batch} (mean of before and after): "
          f"{summary['throughput_vs_in_process']:.2f} (from arrays), "
          f"{summary['throughput_vs_in_process_png']:.2f} (from the same PNG bytes); p95 at "
          f"concurrency 1 / in-process p95: {summary['p95_vs_in_process_at_concurrency_1']:.2f} "
          f"(arrays), {summary['p95_vs_in_process_png_at_concurrency_1']:.2f} (PNG), "
          f"{summary['p95_vs_paired_png_at_concurrency_1']:.2f} (PNG, paired: the reference "
          f"timed after each request, p95 {paired_p95:.1f} ms); 5xx "
          f"{summary['total_5xx']}, lost {summary['total_lost']}; the load generator runs on the "
          f"same {os.cpu_count()} cores")  # fmt: skip
    report = {"machine": machine(), "images": kind, "settings": vars(args), "service": served,
              "in_process": reference, "in_process_after": after,
              "levels": levels_out, "memory_mb": {"start": memory_before, "warm": memory_warm,
              "after": memory_after}, "summary": summary}  # fmt: skip
    if args.json_out:
        Path(args.json_out).write_text(json.dumps(report, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
