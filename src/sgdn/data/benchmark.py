"""The data-pipeline benchmark (``sgdn bench-data``): training samples/s per data worker.

Measures :class:`sgdn.data.pipeline.GraspTargetDataset` with the training augmentation at
320 x 320 (compact targets; the k = 120 multi-hot map is built on the device, so k does not
change host work) on

* ``cornell``: Cornell-like 640 x 480 PNG scenes with rectangles, written to a temporary
  folder (decode, rectangle-to-region label, warp, targets);
* ``synth-folder``: synthetic 320 x 320 scenes written in sgdn format (decode, text label);
* ``synth-memory``: synthetic scenes generated on the fly (generation + pipeline), with
  ``synth-pregenerated`` (the pipeline alone on scenes generated beforehand) and the
  generation rate alone, since scene generation costs more than the pipeline.

Each kind runs ``--repeat`` passes; the best pass is reported (other work on the machine only
slows a pass down) with the spread. ``--json OUT`` writes ``samples_per_s_per_worker`` (the
slowest of the file-based kinds), ``bytes_per_sample`` (host-to-device bytes of one item),
``size``, ``angle_bins``, ``device``, ``settings`` and ``per_kind`` (per kind: the best rate,
``runs``, ``spread``, ``samples_per_cpu_s`` (per CPU second of the process: less disturbed
by other work on a shared machine), ``cpu_runs``, ``bytes_per_sample``; ``synth-memory`` also
``generation``).
"""

from __future__ import annotations

import tempfile
from pathlib import Path


def _cornell_like(root, num: int):
    """Cornell-layout scenes, 640 x 480, one to three rectangles each."""
    import cv2
    import numpy as np

    from sgdn.geometry import GraspRectangle

    rng = np.random.default_rng(0)
    folder = root / "01"
    folder.mkdir(parents=True)
    for k in range(num):
        image = rng.integers(60, 200, (480, 640, 3), dtype=np.uint8)
        image = cv2.GaussianBlur(image, (0, 0), 3)
        lines = []
        for _ in range(int(rng.integers(3, 12))):
            rect = GraspRectangle(
                float(rng.uniform(250, 390)),
                float(rng.uniform(180, 300)),
                float(rng.uniform(-1.5, 1.5)),
                float(rng.uniform(30, 80)),
                float(rng.uniform(15, 30)),
            )
            lines += [f"{x:.2f} {y:.2f}" for x, y in rect.to_cornell_corners()]
        cv2.imwrite(str(folder / f"pcd{100 + k:04d}r.png"), image)
        (folder / f"pcd{100 + k:04d}cpos.txt").write_text("\n".join(lines) + "\n")
    return root


def _measure(dataset, size: int, num: int, repeat: int) -> tuple[list[float], list[float], int]:
    """Samples per wall-clock second and per CPU second of this process, for each of
    ``repeat`` passes over ``num`` items, and the bytes of one item."""
    import time

    import torch

    from sgdn.config import AugmentConfig
    from sgdn.data.pipeline import GraspTargetDataset
    from sgdn.data.transforms import build_train_transform

    torch.manual_seed(0)
    data = GraspTargetDataset(dataset, build_train_transform(AugmentConfig(crop_size=size)))
    item = data[0]
    nbytes = sum(v.numel() * v.element_size() for v in item.values())
    rates, cpu_rates = [], []
    for _ in range(repeat):
        start, cpu_start = time.perf_counter(), time.process_time()
        for i in range(num):
            data[i % len(data)]
        rates.append(num / (time.perf_counter() - start))
        cpu_rates.append(num / max(time.process_time() - cpu_start, 1e-9))
    return rates, cpu_rates, int(nbytes)


def _generation_rates(synth, num: int, repeat: int) -> list[float]:
    """Scenes/s of generating the in-memory synthetic scenes alone (no transform)."""
    import time

    rates = []
    for _ in range(repeat):
        start = time.perf_counter()
        for i in range(num):
            synth[i % len(synth)]
        rates.append(num / (time.perf_counter() - start))
    return rates


def _device() -> str:
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        for line in open("/proc/cpuinfo").read().splitlines():  # Linux: the model name
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    return f"CPU {cpu}, this process may use {cores} core(s)"


def _stats(rates: list[float], cpu_rates: list[float] | None = None) -> dict:
    out = {"samples_per_s_per_worker": max(rates), "runs": rates, "spread": max(rates) - min(rates)}
    if cpu_rates is not None:  # less disturbed by other work on a shared machine
        out["samples_per_cpu_s"] = max(cpu_rates)
        out["cpu_runs"] = cpu_rates
    return out


def benchmark_data(
    num: int = 60, size: int = 320, bins: int = 120, repeat: int = 3, log=print
) -> dict:
    """Run every kind of the module docstring; returns the result it describes."""
    import torch

    from sgdn.data import open_dataset
    from sgdn.data.synth import SynthConfig, SynthDataset
    from sgdn.data.writers import write_dataset

    if num < 1 or repeat < 1:
        raise ValueError("--num and --repeat must be >= 1")
    torch.set_num_threads(1)
    import cv2

    cv2.setNumThreads(1)
    settings = {
        "size": size,
        "angle_bins": bins,
        "num": num,
        "repeat": repeat,
        "augment": "train: label-centred crop, rotation in [0, 2pi), zoom 0.9-1.1, no flip",
        "threads": "torch 1, cv2 1 (one worker process)",
        "inputs": "cornell 640x480 PNG + rectangles; synth image_size = size (sgdn folder: PNG "
        "+ depth TIFF + mask PNG + Label.txt)",
    }
    device = _device()
    log(
        f"bench-data on {device}: crop {size}x{size}, k = {bins} (multi-hot built "
        f"on the device: host work does not depend on k), {num} samples x {repeat} "
        "passes per kind, best pass reported (spread = best - worst)"
    )
    log(f"  settings: {settings['augment']}; threads {settings['threads']}")
    per_kind = {}
    with tempfile.TemporaryDirectory() as tmp:
        cornell = open_dataset(f"cornell:{_cornell_like(Path(tmp) / 'cornell', num)}")
        synth = SynthDataset(num, 0, SynthConfig(image_size=size))
        folder = open_dataset(f"sgdn:{write_dataset(synth, Path(tmp) / 'synth', 'sgdn')}")
        pregenerated = [synth[i] for i in range(len(synth))]
        for kind, dataset in (
            ("cornell", cornell),
            ("synth-folder", folder),
            ("synth-memory", synth),
            ("synth-pregenerated", pregenerated),
        ):
            rates, cpu_rates, nbytes = _measure(dataset, size, num, repeat)
            per_kind[kind] = {**_stats(rates, cpu_rates), "bytes_per_sample": nbytes}
        per_kind["synth-memory"]["generation"] = _stats(_generation_rates(synth, num, repeat))
    notes = {
        "synth-memory": "scene generation + pipeline",
        "synth-pregenerated": "pipeline only, on scenes generated beforehand",
    }
    for kind, value in per_kind.items():
        rate, spread = value["samples_per_s_per_worker"], value["spread"]
        note = f" ({notes[kind]})" if kind in notes else ""
        log(
            f"{kind:18s} {rate:7.1f} samples/s per worker (spread {spread:5.1f}; "
            f"{value['samples_per_cpu_s']:6.1f} per CPU second), "
            f"{value['bytes_per_sample'] / 1e6:.2f} MB per sample{note}"
        )
    generation = per_kind["synth-memory"]["generation"]
    log(
        f"{'synth generation':18s} {generation['samples_per_s_per_worker']:7.1f} scenes/s "
        f"(spread {generation['spread']:5.1f}), generation alone"
    )
    result = {
        "samples_per_s_per_worker": min(
            per_kind[k]["samples_per_s_per_worker"] for k in ("cornell", "synth-folder")
        ),
        "bytes_per_sample": max(v["bytes_per_sample"] for v in per_kind.values()),
        "size": size,
        "angle_bins": bins,
        "device": device,
        "settings": settings,
        "per_kind": per_kind,
    }
    log(
        f"samples_per_s_per_worker (slowest file-based kind): "
        f"{result['samples_per_s_per_worker']:.1f}; bytes_per_sample: {result['bytes_per_sample']}"
    )
    return result


def benchmark_real_data(spec: str, cfg, repeat: int = 2, log=print) -> dict:
    """Training samples/s per worker on a real dataset (``spec``) with the training pipeline of
    the experiment ``cfg`` (its augmentation, region rule and crop), decoding every file
    (``decode``), and from the decode-and-resize cache (``cached``, in a fresh temporary
    folder, after one pass fills it: ``cache_fill_s``)."""
    import time
    from dataclasses import replace

    import cv2
    import torch

    from sgdn.data import open_dataset
    from sgdn.data.cache import ResizedCache
    from sgdn.data.labels import RegionRule
    from sgdn.data.pipeline import GraspTargetDataset
    from sgdn.data.transforms import build_train_transform

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    dataset = open_dataset(spec)
    augment = cfg.data.augment
    region = RegionRule.from_config(cfg.data)
    device = _device()
    log(
        f"bench-data on {device}: {len(dataset)} samples of {spec}, training pipeline of "
        f"{cfg.name} ({augment.crop_size} px crops, scale {augment.scale:g}, long side "
        f"{augment.long_side}), {repeat} passes, best reported; torch 1 thread, cv2 1 thread"
    )
    with tempfile.TemporaryDirectory() as tmp:
        cached = ResizedCache(dataset, tmp, augment.scale, augment.long_side, region)
        kinds = {
            "decode": GraspTargetDataset(dataset, build_train_transform(augment), region=region),
            "cached": GraspTargetDataset(
                cached, build_train_transform(replace(augment, scale=1.0, long_side=None)),
                region=region,
            ),
        }  # fmt: skip
        fill = time.perf_counter()
        for i in range(len(dataset)):
            cached[i]
        fill = time.perf_counter() - fill
        per_kind = {}
        for kind, data in kinds.items():
            rates = []
            for _ in range(repeat):
                start = time.perf_counter()
                for i in range(len(data)):
                    data[i]
                rates.append(len(data) / (time.perf_counter() - start))
            per_kind[kind] = _stats(rates)
            log(
                f"{kind:8s} {max(rates):7.1f} samples/s per worker (spread {per_kind[kind]['spread']:.1f})"
            )
    log(f"filling the cache took {fill:.1f} s ({len(dataset) / fill:.1f} samples/s, once)")
    return {"data": spec, "device": device, "per_kind": per_kind, "cache_fill_s": fill}
