"""Latency and throughput of a detector: the network alone and end to end.

* ``network``: a ready float batch ``[B, 3, S, S]`` on the device (the one pre-processing
  makes) through the model (synchronised on CUDA), in the chosen precision;
* ``end_to_end``: ``B`` uint8 RGB images of ``image_size`` on the host through
  :meth:`GraspDetector.detect` (crop/resize, host-to-device copy, network, best-grasp decode,
  mapping back to original pixels);
* ``from_png``: the same images as PNG bytes, decoded (OpenCV, as files and the service are)
  and then detected: the data side of inference included;
* ``peaks``: multi-grasp peak picking on the device (:func:`sgdn.decoding.peak_points`,
  ``top_k`` peaks, synchronised) on the network's outputs, to compare with the network's time.

Each is run ``warmup`` times untimed, then ``iterations`` times; p50/p95 are per-call latency
in milliseconds and ``images_per_s`` is ``B / mean latency``.
"""

from __future__ import annotations

import platform
import resource
import time
from collections.abc import Callable, Sequence

import numpy as np
import torch

from sgdn.decoding import peak_points
from sgdn.detect.detector import GraspDetector
from sgdn.runtime import cpu_capabilities, synchronize


def time_calls(fn: Callable[[], object], device, warmup: int, iterations: int, batch: int) -> dict:
    """p50/p95 latency (ms) and images/s of ``fn`` after ``warmup`` untimed calls."""
    for _ in range(warmup):
        fn()
    synchronize(device)
    times = []
    for _ in range(iterations):
        start = time.perf_counter()
        fn()
        synchronize(device)
        times.append(time.perf_counter() - start)
    ms = np.array(times) * 1000.0
    return {
        "p50_ms": float(np.percentile(ms, 50)),
        "p95_ms": float(np.percentile(ms, 95)),
        "mean_ms": float(ms.mean()),
        "images_per_s": float(batch / (ms.mean() / 1000.0)),
    }


def peak_memory_mb(device: torch.device) -> float:
    """Peak CUDA memory allocated (device) or the process's peak resident set (CPU), MiB."""
    if device.type == "cuda":
        return torch.cuda.max_memory_allocated(device) / 2**20
    rss_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return rss_kb / 1024.0 if platform.system() != "Darwin" else rss_kb / 2**20


def benchmark(
    detector: GraspDetector,
    batch_sizes: Sequence[int] = (1, 8, 32),
    image_size: tuple[int, int] = (480, 640),
    warmup: int = 3,
    iterations: int = 10,
    top_k: int = 120,
    seed: int = 0,
) -> list[dict]:
    """One result dict per batch size (see the module docstring)."""
    device = detector.device
    rng = np.random.default_rng(seed)
    results = []
    for batch in batch_sizes:
        if device.type == "cuda":
            torch.cuda.reset_peak_memory_stats(device)
        images = [_scene(rng, image_size) for _ in range(batch)]
        inputs, _ = detector.preprocess(images)  # the exact tensor end to end feeds the network
        first = time.perf_counter()
        detector.network(inputs)  # with torch.compile: the compilation for this shape
        synchronize(device)
        first_call_s = time.perf_counter() - first
        network = time_calls(
            lambda x=inputs: detector.network(x), device, warmup, iterations, batch
        )
        end_to_end = time_calls(
            lambda x=images: detector.detect(x), device, warmup, iterations, batch
        )
        encoded = [_png(image) for image in images]
        from_png = time_calls(
            lambda x=encoded: detector.detect([_decode(b) for b in x]),
            device, warmup, iterations, batch,
        )  # fmt: skip
        outputs = detector.network(inputs)
        peaks = time_calls(
            lambda o=outputs: peak_points(o, top_k, detector.min_distance, threshold=0.0),
            device, warmup, iterations, batch,
        )  # fmt: skip
        results.append(
            {
                "batch_size": int(batch),
                "network": network,
                "end_to_end": end_to_end,
                "from_png": from_png,
                "peaks": {**peaks, "top_k": top_k,
                          "share_of_network": peaks["mean_ms"] / network["mean_ms"]},
                "peak_memory_mb": peak_memory_mb(device),
                "first_call_s": first_call_s,
            }
        )  # fmt: skip
    return results


def _scene(rng: np.random.Generator, size: tuple[int, int]) -> np.ndarray:
    """A smooth random picture (noise would make PNG decoding unrealistically slow)."""
    import cv2

    coarse = rng.integers(0, 256, (max(2, size[0] // 16), max(2, size[1] // 16), 3), np.uint8)
    return cv2.resize(coarse, (size[1], size[0]), interpolation=cv2.INTER_CUBIC)


def _png(image: np.ndarray) -> bytes:
    import cv2

    return cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))[1].tobytes()


def _decode(data: bytes) -> np.ndarray:
    import cv2

    return cv2.cvtColor(
        cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB
    )


def environment(detector: GraspDetector) -> dict:
    """Device, dtype, threads, versions and the model, reported beside every figure."""
    from sgdn import __version__
    from sgdn.model import count_parameters

    device, cfg = detector.device, detector.config
    name = torch.cuda.get_device_name(device) if device.type == "cuda" else platform.processor()
    return {
        "device": str(device),
        "device_name": name or platform.machine(),
        "dtype": detector.dtype,
        "backend": detector.backend,
        "cpu": cpu_capabilities(),
        "channels_last": detector.channels_last,
        "compiled": detector.compiled,
        "threads": torch.get_num_threads(),
        "torch_version": torch.__version__,
        "sgdn_version": __version__,
        "input_size": detector.input_size,
        "model": {
            "backbone": cfg.model.backbone if cfg else None,
            "num_angle_bins": cfg.model.num_angle_bins if cfg else None,
            "parameters": count_parameters(detector.model) if detector.backend == "torch" else None,
        },
    }


def describe_environment(env: dict) -> str:
    """The line ``sgdn bench`` prints before its table."""
    model = env["model"]
    cpu = env["cpu"]
    return (
        f"CPU {cpu['name']} (flags {', '.join(cpu['flags']) or 'none'}; torch {cpu['torch_capability']}); "
        f"device {env['device']} ({env['device_name']}), dtype {env['dtype']}, threads "
        f"{env['threads']}, torch {env['torch_version']}, {model['backbone']} "
        f"k={model['num_angle_bins']} at {env['input_size']}px"
    )


def format_results(results: list[dict]) -> str:
    """The table ``sgdn bench`` prints: one row per precision and batch size (milliseconds,
    images/s, the share of peak picking in the network's time, peak memory)."""
    rows = [
        f"{'dtype':>5} {'batch':>5} {'net p50 ms':>10} {'net p95 ms':>10} {'net img/s':>10} "
        f"{'e2e p50 ms':>10} {'e2e p95 ms':>10} {'e2e img/s':>10} {'+png p50':>9} "
        f"{'peaks %':>8} {'mem MiB':>8}"
    ]
    for r in results:
        n, e = r["network"], r["end_to_end"]
        rows.append(
            f"{r.get('dtype', ''):>5} {r['batch_size']:>5} {n['p50_ms']:>10.1f} {n['p95_ms']:>10.1f} "
            f"{n['images_per_s']:>10.1f} {e['p50_ms']:>10.1f} {e['p95_ms']:>10.1f} "
            f"{e['images_per_s']:>10.1f} {r['from_png']['p50_ms']:>9.1f} "
            f"{100 * r['peaks']['share_of_network']:>7.1f}% "
            f"{r['peak_memory_mb']:>8.0f}"
        )
    return "\n".join(rows)
