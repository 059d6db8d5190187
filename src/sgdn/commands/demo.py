"""``sgdn demo``: the whole job on embedded data, on a CPU, in under ten minutes.

1. generate synthetic top-down table scenes (:mod:`sgdn.data.synth`): training scenes, a few
   validation scenes for the training curves, and held-out test scenes, each from its own seed;
2. train the small configuration (``configs/cpu_small.yaml`` plus the demo's overrides below)
   with :func:`sgdn.train.trainer.fit` under a wall-clock budget (``--minutes``);
3. score the final model on the held-out test scenes with the rectangle metric, direction-aware
   (one-directional labels compared on the circle) and symmetric (mod pi);
4. write into ``--out``: ``checkpoint.pt`` (for ``sgdn predict / eval / export``),
   ``metrics.json`` (the keys of ``sgdn eval-predictions``' OUT with ``accuracy`` =
   direction-aware, plus ``accuracy_symmetric``, ``train_seconds``, ``images_per_s``),
   ``overlays/*.png`` of test scenes, ``curves.png`` and the training run in ``run/``.

The test scenes never influence training: the model scored is the last one (no checkpoint is
picked on them) and validation uses its own scenes.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

NAME = "demo"
HELP = (
    "Train and evaluate the small model on synthetic scenes (CPU, < 10 min); see DIR/metrics.json."
)

# The demo's settings on top of configs/cpu_small.yaml (which may change independently).
SCENE_SIZE = 128  # synthetic scene side in pixels
INPUT_SIZE = 64  # network input side: scenes are resized by INPUT_SIZE / SCENE_SIZE
LABEL_RADIUS_PX = 3.0  # label width (at 320 px, scaled): thin lines are slow to learn
TRAIN_SCENES = 768
VAL_SCENES = 48
TEST_SCENES = 200
DEMO_OVERRIDES = [
    f"model.input_size={INPUT_SIZE}",
    f"data.augment.crop_size={INPUT_SIZE}",
    f"data.augment.scale={INPUT_SIZE / SCENE_SIZE}",
    "data.augment.center=image",
    "data.augment.zoom_range=[1.0,1.0]",
    "data.eval_crop=center",
    "train.epochs=1000",
    "train.val_every=2",
    "loss.positive_weight=4.0",
    "train.num_workers=0",
    "train.device=auto",
]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="demo_out", help="output folder (default demo_out)")
    parser.add_argument(
        "--minutes", type=float, default=6.5, help="training budget in minutes (default 6.5)"
    )
    parser.add_argument("--train-scenes", type=int, default=TRAIN_SCENES)
    parser.add_argument("--test-scenes", type=int, default=TEST_SCENES)
    parser.add_argument("--val-scenes", type=int, default=VAL_SCENES)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--config", default=None, help="default: configs/cpu_small.yaml")
    parser.add_argument("--overlays", type=int, default=8, help="test scenes to draw")
    parser.add_argument(
        "overrides", nargs="*", default=[], help="config overrides, e.g. train.lr=2e-3"
    )


def default_config_path() -> Path | None:
    """``cpu_small.yaml`` shipped inside the package (``configs/`` of the source tree links there)."""
    import sgdn

    candidate = Path(sgdn.__file__).resolve().parent / "configs" / "cpu_small.yaml"
    return candidate if candidate.is_file() else None


def demo_config(config: str | None, overrides: list[str], minutes: float):
    from sgdn.config import load_config

    path = Path(config) if config else default_config_path()
    if config and not Path(config).is_file():
        raise FileNotFoundError(f"config {config} does not exist")
    all_overrides = [*DEMO_OVERRIDES, f"train.max_minutes={minutes}", *overrides]
    return load_config(path, all_overrides), path


def make_scenes(num_train: int, num_val: int, num_test: int, seed: int):
    """(train, val, test) in-memory synthetic datasets with disjoint seeds, and the config."""
    from sgdn.data.dataset import InMemoryDataset
    from sgdn.data.synth import SynthConfig, SynthDataset

    cfg = SynthConfig(image_size=SCENE_SIZE, label_radius_px=LABEL_RADIUS_PX)
    parts = [
        InMemoryDataset.of(SynthDataset(num, seed=seed * 1000 + offset, cfg=cfg))
        for num, offset in ((num_train, 1), (num_val, 2), (num_test, 3))
    ]
    return (*parts, cfg)


def run(args: argparse.Namespace) -> int:
    from sgdn.checkpoint import save_checkpoint
    from sgdn.commands.eval_predictions import format_result
    from sgdn.detect.detector import GraspDetector
    from sgdn.detect.drawing import overlay_panel, save_png
    from sgdn.detect.evaluate import detect_dataset
    from sgdn.io import atomic_write_json
    from sgdn.metric import MetricSettings, evaluate_predictions
    from sgdn.train.trainer import fit

    if args.minutes <= 0:
        raise ValueError(f"--minutes must be > 0, got {args.minutes}")
    started = time.time()
    out = Path(args.out)
    cfg, config_path = demo_config(args.config, list(args.overrides), args.minutes)
    print(f"sgdn demo: config {config_path or '(built-in defaults)'} + demo overrides")
    train, val, test, synth_cfg = make_scenes(
        args.train_scenes, args.val_scenes, args.test_scenes, args.seed
    )
    print(
        f"generated {len(train)} train / {len(val)} validation / {len(test)} test scenes "
        f"({SCENE_SIZE}x{SCENE_SIZE}) in {time.time() - started:.1f}s"
    )
    train_start = time.time()
    summary = fit(cfg, out / "run", train_dataset=train, val_dataset=val, progress=False)
    train_seconds = time.time() - train_start
    model, cfg = summary["model"], summary["config"]  # cfg now holds the resolved gripper base
    extra = {"demo": {"scene_size": SCENE_SIZE, "label_radius_px": LABEL_RADIUS_PX}}
    save_checkpoint(
        out / "checkpoint.pt", model, None, None, summary["epochs_completed"], cfg, extra
    )
    detector = GraspDetector.from_config(cfg, model, device=next(model.parameters()).device)
    predictions, timing = detect_dataset(detector, test)
    truth = {image_id: test.ground_truth(image_id) for image_id in test.image_ids}
    result = evaluate_predictions(predictions, truth, MetricSettings(angle_mode="directional"))
    symmetric = evaluate_predictions(predictions, truth, MetricSettings(angle_mode="symmetric"))
    result["images_per_s"] = timing["images_per_s"]
    result.update(
        data=f"synth:{len(test)}:{args.seed * 1000 + 3}:{SCENE_SIZE}",
        num_dropped_predictions=0,
        num_dropped_ground_truth=0,
        accuracy_symmetric=symmetric["accuracy"],
        train_seconds=train_seconds,
        epochs=summary["epochs_completed"],
        num_train_scenes=len(train),
        total_seconds=time.time() - started,
    )
    _write_overlays(
        out / "overlays", detector, test, predictions, args.overlays, overlay_panel, save_png
    )
    if (out / "run" / "curves.png").is_file():
        shutil.copyfile(out / "run" / "curves.png", out / "curves.png")
    result["total_seconds"] = time.time() - started
    atomic_write_json(out / "metrics.json", result)
    print(_table(result))
    print(format_result(result))
    print(
        f"wrote {out}/checkpoint.pt, metrics.json, curves.png, overlays/. Next: "
        f"sgdn predict --checkpoint {out}/checkpoint.pt IMAGE --out preds"
    )
    return 0


def _write_overlays(folder, detector, test, predictions, count, overlay_panel, save_png) -> None:
    for image_id in test.image_ids[:count]:
        sample = test[test.image_ids.index(image_id)]
        detection = detector.detect(sample.image, return_maps=True)
        panel = overlay_panel(
            sample.image, predictions[image_id], detection.maps, sample.rectangles, zoom=3.0
        )
        save_png(Path(folder) / f"{image_id}.png", panel)


def _table(result: dict) -> str:
    rows = [
        ("accuracy (direction-aware)", f"{100 * result['accuracy']:.1f} %"),
        ("accuracy (symmetric, mod pi)", f"{100 * result['accuracy_symmetric']:.1f} %"),
        ("test scenes", str(result["num_images"])),
        ("images/s (end to end)", f"{result['images_per_s']:.1f}"),
        ("training time", f"{result['train_seconds']:.0f} s ({result['epochs']} epochs)"),
        ("total time", f"{result['total_seconds']:.0f} s"),
    ]
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)
