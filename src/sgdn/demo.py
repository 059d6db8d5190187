"""The demo: the whole job on embedded data, on a CPU, in under ten minutes.

1. generate synthetic top-down table scenes (:mod:`sgdn.data.synth`): training scenes, a few
   validation scenes for the training curves, and held-out test scenes, each from its own seed;
2. train the small configuration (``configs/cpu_small.yaml`` plus :data:`DEMO_OVERRIDES`) with
   :func:`sgdn.train.trainer.fit` under a wall-clock budget;
3. score the final model on the held-out test scenes with the rectangle metric, direction-aware
   (one-directional labels compared on the circle) and symmetric (mod pi);
4. write into the output folder: ``checkpoint.pt`` (for ``sgdn predict / eval / export``),
   ``metrics.json`` (the keys of ``sgdn eval-predictions``' OUT with ``accuracy`` =
   direction-aware, plus ``accuracy_symmetric``, ``train_seconds``, ``images_per_s``),
   ``overlays/*.png`` of test scenes, ``curves.png`` and the training run in ``run/`` (an
   earlier demo's run there is replaced: ``make demo`` runs again as it ran the first time).

The test scenes never influence training: the model scored is the last one (no checkpoint is
picked on them) and validation uses its own scenes.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

SCENE_SIZE = 128  # synthetic scene side in pixels
INPUT_SIZE = 64  # network input side: scenes are resized by INPUT_SIZE / SCENE_SIZE
LABEL_RADIUS_PX = 3.0  # label width (at 320 px, scaled): thin lines are slow to learn
DEMO_OVERRIDES = (
    f"model.input_size={INPUT_SIZE}",
    f"data.augment.crop_size={INPUT_SIZE}",
    f"data.augment.scale={INPUT_SIZE / SCENE_SIZE}",
    "data.augment.center=image",
    "data.augment.zoom_range=[1.0,1.0]",
    "detect.crop=center",
    "train.epochs=1000",
    "train.val_every=2",
    "loss.positive_weight=4.0",
    # one-way grasps (objects against walls): tell theta from theta + pi (README "Training")
    "loss.direction_weight=0.3",
    "train.num_workers=0",
    "train.device=auto",
)
"""The demo's settings on top of ``configs/cpu_small.yaml`` (which may change independently)."""


@dataclass(frozen=True)
class DemoSettings:
    """One demo run (``sgdn demo``'s flags)."""

    out: Path = Path("demo_out")
    minutes: float = 6.5  # training budget: the demo must end within ten minutes on 2 cores
    train_scenes: int = 768
    val_scenes: int = 48  # for the training curves only
    test_scenes: int = 200  # held out: the demo's score
    seed: int = 0
    config: Path | None = None  # default: the packaged configs/cpu_small.yaml
    overlays: int = 8  # test scenes drawn
    sim_trials: int = 30  # simulated grasp trials of the trained model at the end (0: none)
    overrides: tuple[str, ...] = field(default_factory=tuple)  # section.field=value

    def __post_init__(self) -> None:
        if not self.minutes > 0:
            raise ValueError(f"--minutes must be > 0, got {self.minutes}")
        counts = (self.train_scenes, self.val_scenes, self.test_scenes)
        if min(counts) < 1:
            raise ValueError(f"scene counts must be >= 1, got {counts}")
        if self.sim_trials < 0 or self.overlays < 0:
            raise ValueError(
                f"--sim-trials and --overlays must be >= 0 (0: none), got {self.sim_trials} "
                f"and {self.overlays}"
            )


def default_config_path() -> Path | None:
    """``cpu_small.yaml`` shipped inside the package (``configs/`` of the source tree links there)."""
    from sgdn.config import packaged_config

    try:
        return packaged_config("cpu_small")
    except FileNotFoundError:
        return None


def demo_config(settings: DemoSettings):
    """The experiment config of a demo run and the file it came from."""
    from sgdn.config import load_config

    if settings.config is not None and not Path(settings.config).is_file():
        raise FileNotFoundError(f"config {settings.config} does not exist")
    path = Path(settings.config) if settings.config else default_config_path()
    overrides = [*DEMO_OVERRIDES, f"train.max_minutes={settings.minutes}", *settings.overrides]
    return load_config(path, overrides), path


def make_scenes(num_train: int, num_val: int, num_test: int, seed: int):
    """(train, val, test) in-memory synthetic datasets with disjoint seeds."""
    from sgdn.data.dataset import InMemoryDataset
    from sgdn.data.synth import SynthConfig, SynthDataset

    cfg = SynthConfig(image_size=SCENE_SIZE, label_radius_px=LABEL_RADIUS_PX)
    return tuple(
        InMemoryDataset.of(SynthDataset(num, seed=seed * 1000 + offset, cfg=cfg))
        for num, offset in ((num_train, 1), (num_val, 2), (num_test, 3))
    )


def run_demo(settings: DemoSettings, log=print) -> dict:
    """Run the demo (module docstring); returns what ``metrics.json`` holds."""
    from sgdn.checkpoint import save_checkpoint
    from sgdn.detect.detector import GraspDetector
    from sgdn.detect.evaluate import detect_dataset
    from sgdn.io import atomic_write_json
    from sgdn.metric import MetricSettings, evaluate_predictions
    from sgdn.train.trainer import fit

    started = time.time()
    out = Path(settings.out)
    cfg, config_path = demo_config(settings)
    log(f"sgdn demo: config {config_path or '(built-in defaults)'} + demo overrides")
    train, val, test = make_scenes(
        settings.train_scenes, settings.val_scenes, settings.test_scenes, settings.seed
    )
    log(
        f"generated {len(train)} train / {len(val)} validation / {len(test)} test scenes "
        f"({SCENE_SIZE}x{SCENE_SIZE}) in {time.time() - started:.1f}s"
    )
    train_start = time.time()
    summary = fit(
        cfg, out / "run", train_dataset=train, val_dataset=val, progress=False, log=log,
        overwrite=True,
    )  # fmt: skip
    train_seconds = time.time() - train_start
    model, cfg = summary["model"], summary["config"]  # cfg holds the resolved gripper base
    extra = {"demo": {"scene_size": SCENE_SIZE, "label_radius_px": LABEL_RADIUS_PX}}
    save_checkpoint(
        out / "checkpoint.pt", model, None, None, summary["epochs_completed"], cfg, extra
    )
    detector = GraspDetector.from_config(cfg, model, device=next(model.parameters()).device)
    predictions, timing = detect_dataset(detector, test)
    truth = {image_id: test.ground_truth(image_id) for image_id in test.image_ids}
    result = evaluate_predictions(predictions, truth, MetricSettings(angle_mode="directional"))
    symmetric = evaluate_predictions(predictions, truth, MetricSettings(angle_mode="symmetric"))
    result.update(
        images_per_s=timing["images_per_s"],
        dtype=detector.dtype,
        data=f"synth:{len(test)}:{settings.seed * 1000 + 3}:{SCENE_SIZE}",
        num_dropped_predictions=0,
        num_dropped_ground_truth=0,
        accuracy_symmetric=symmetric["accuracy"],
        train_seconds=train_seconds,
        epochs=summary["epochs_completed"],
        num_train_scenes=len(train),
    )
    write_overlays(out / "overlays", detector, test, predictions, settings.overlays)
    result.update(simulated_trials(detector, settings, log))
    if (out / "run" / "curves.png").is_file():
        shutil.copyfile(out / "run" / "curves.png", out / "curves.png")
    result["total_seconds"] = time.time() - started
    atomic_write_json(out / "metrics.json", result)
    return result


def simulated_trials(detector, settings: DemoSettings, log=print) -> dict:
    """A short MuJoCo trial run of the trained model (:func:`sgdn.sim.runner.demo_metrics`):
    ``sim_success_rate`` and its interval, or a note when offscreen rendering or the sim extra
    is missing."""
    if settings.sim_trials < 1:
        return {}
    from sgdn.extras import MissingExtra
    from sgdn.sim.backend import RenderingUnavailable

    try:
        from sgdn.sim.runner import demo_metrics  # imports MuJoCo

        return demo_metrics(detector, num=settings.sim_trials, seed=settings.seed)
    except (RenderingUnavailable, MissingExtra) as error:
        log(f"simulated trials skipped: {error}")
        return {"sim_skipped": str(error)}


def write_overlays(folder, detector, test, predictions, count: int) -> None:
    """Overlay panels (detections and the network's maps) of the first ``count`` test scenes."""
    from sgdn.detect.drawing import overlay_panel, save_png

    for index, image_id in enumerate(test.image_ids[:count]):
        sample = test[index]
        detection = detector.detect(sample.image, return_maps=True)
        panel = overlay_panel(
            sample.image, predictions[image_id], detection.maps, sample.rectangles, zoom=3.0
        )
        save_png(Path(folder) / f"{image_id}.png", panel)


def format_demo_table(result: dict) -> str:
    """The demo's printed table: accuracy both ways, scenes, speed and time."""
    rows = [
        ("accuracy (direction-aware)", f"{100 * result['accuracy']:.1f} %"),
        ("accuracy (symmetric, mod pi)", f"{100 * result['accuracy_symmetric']:.1f} %"),
        ("test scenes", str(result["num_images"])),
        ("images/s (end to end)", f"{result['images_per_s']:.1f} ({result['dtype']})"),
        ("training time", f"{result['train_seconds']:.0f} s ({result['epochs']} epochs)"),
        *_sim_rows(result),
        ("total time", f"{result['total_seconds']:.0f} s"),
    ]
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name:<{width}}  {value}" for name, value in rows)


def _sim_rows(result: dict) -> list[tuple[str, str]]:
    if "sim_success_rate" not in result:
        return []
    low, high = result["sim_ci95"]
    trials = result["sim_num_trials"]
    return [
        (
            f"sim grasp success ({trials} trials)",
            f"{100 * result['sim_success_rate']:.0f} % [{100 * low:.0f}-{100 * high:.0f}], "
            f"{result['sim_seconds']:.0f} s",
        )
    ]
