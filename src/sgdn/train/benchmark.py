"""Training throughput benchmark: ``python -m sgdn.train.benchmark --config FILE``.

Measures training samples/s of a config on this machine, two ways:

* ``model``: forward + loss + backward + Adam step on batches already in memory (the compute
  ceiling);
* ``pipeline`` (with ``--data SPEC``): the real training loop (DataLoader with
  ``train.num_workers`` workers, augmentation, targets), reporting the fraction of the time spent
  waiting for the next batch (``data_wait_fraction``; ~0 means no step waits on data).

Prints the device, the settings and the numbers, and ``--json OUT`` writes them.
"""

from __future__ import annotations

import argparse
import platform
import time

import torch

from sgdn.config import ExperimentConfig, config_to_dict, load_config
from sgdn.model import build_model, count_parameters
from sgdn.model.losses import SGDNLoss
from sgdn.runtime import Runtime, make_runtime, synchronize
from sgdn.train.loaders import split_indices, target_datasets, train_loader
from sgdn.train.trainer import train_one_epoch


def _random_batch(cfg: ExperimentConfig, device: torch.device) -> dict[str, torch.Tensor]:
    b, s = cfg.train.batch_size, cfg.model.input_size
    angles = torch.rand(b, 4, s, s, device=device) * 6.28
    angles[:, 1:] = float("nan")
    return {
        "image": torch.randint(0, 256, (b, 3, s, s), dtype=torch.uint8, device=device),
        "confidence": (torch.rand(b, s, s, device=device) < 0.05).to(torch.uint8),
        "angles": angles.half(),
        "any_angle": torch.zeros(b, s, s, dtype=torch.bool, device=device),
        "width": (torch.rand(b, s, s, device=device) * 60).half(),
    }


def benchmark_model(cfg: ExperimentConfig, runtime: Runtime, steps: int, warmup: int = 2) -> float:
    """Training samples/s on in-memory batches (forward, loss, backward, optimizer step)."""
    model = build_model(cfg.model).to(runtime.device).train()
    if runtime.channels_last:
        model = model.to(memory_format=torch.channels_last)
    loss_fn = SGDNLoss(cfg.loss, cfg.model.num_angle_bins).to(runtime.device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.train.lr)
    batch = _random_batch(cfg, runtime.device)
    images = batch["image"].float() / 255.0
    if runtime.channels_last:
        images = images.contiguous(memory_format=torch.channels_last)
    for step in range(warmup + steps):
        if step == warmup:
            synchronize(runtime.device)
            start = time.perf_counter()
        with runtime.autocast():
            outputs = model(images)
        loss = loss_fn(outputs, batch)["total"]
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
    synchronize(runtime.device)
    return steps * cfg.train.batch_size / (time.perf_counter() - start)


def benchmark_pipeline(cfg: ExperimentConfig, runtime: Runtime, steps: int) -> dict:
    """The real training loop for ``steps`` batches: samples/s and data-wait fraction."""
    from sgdn.data import open_dataset

    dataset = open_dataset(cfg.data.spec)
    train_idx, val_idx = split_indices(dataset, cfg)
    train_set, _ = target_datasets(cfg, dataset, dataset, train_idx, val_idx)
    model = build_model(cfg.model).to(runtime.device)
    if runtime.channels_last:
        model = model.to(memory_format=torch.channels_last)
    loss_fn = SGDNLoss(cfg.loss, cfg.model.num_angle_bins).to(runtime.device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.train.lr)
    loader = train_loader(train_set, runtime, cfg)
    train_one_epoch(model, loss_fn, loader, optimizer, runtime, 0, 2)  # warm-up, workers start
    loader.sampler.set_epoch(1)
    result = train_one_epoch(model, loss_fn, loader, optimizer, runtime, 1, steps)
    return {k: result[k] for k in ("samples_per_s", "data_wait_fraction", "steps")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sgdn.train.benchmark", description=__doc__)
    parser.add_argument("--config", required=True)
    parser.add_argument("--data", help="dataset spec: also time the real data pipeline")
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--json", metavar="OUT")
    parser.add_argument("overrides", nargs="*", metavar="section.field=value")
    args = parser.parse_args(argv)
    overrides = list(args.overrides) + ([f"data.spec={args.data}"] if args.data else [])
    cfg = load_config(args.config, overrides)
    runtime = make_runtime(cfg.train)
    device = (
        torch.cuda.get_device_name(runtime.device)
        if runtime.device.type == "cuda"
        else f"CPU {platform.processor() or platform.machine()}, {torch.get_num_threads()} threads"
    )
    report = {
        "device": device,
        "torch": torch.__version__,
        "backbone": cfg.model.backbone,
        "num_angle_bins": cfg.model.num_angle_bins,
        "input_size": cfg.model.input_size,
        "batch_size": cfg.train.batch_size,
        "amp": str(runtime.amp_dtype).replace("torch.", "") if runtime.amp_dtype else "float32",
        "channels_last": runtime.channels_last,
        "parameters": count_parameters(build_model(cfg.model)),
        "model_samples_per_s": benchmark_model(cfg, runtime, args.steps),
    }
    if args.data:
        report["num_workers"] = cfg.train.num_workers
        report.update(
            {f"pipeline_{k}": v for k, v in benchmark_pipeline(cfg, runtime, args.steps).items()}
        )
    for key, value in report.items():
        print(f"{key:>30}: {value:.2f}" if isinstance(value, float) else f"{key:>30}: {value}")
    if args.json:
        from sgdn.io import atomic_write_json

        atomic_write_json(args.json, {**report, "config": config_to_dict(cfg)})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
