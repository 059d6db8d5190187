"""Every script of ``benchmarks/`` runs: its ``--help``, and a tiny real run of each where one
fits in seconds (a random-weights checkpoint, four photos, one trial); ``real_photos.py`` and
``fine_tune_own.py``, whose runs train for minutes, build and pool their commands with the
training and scoring stubbed; ``load_serve.py`` and ``serve_ab.py``, whose services run for
minutes on a shared CPU, measure their in-process reference. A new script needs its entry in
``SMOKE``."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import write_tiny_checkpoint
from sgdn.config import load_config

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
SMOKE = {  # script -> the test of its tiny run (beside --help)
    "cpu_speed.py": "test_cpu_speed_writes_its_figures",
    "fine_tune_own.py": "test_fine_tune_own_splits_each_object_in_halves",
    "load_serve.py": "test_load_serve_and_serve_ab_measure_the_in_process_reference",
    "real_photos.py": "test_real_photos_pools_the_folds_of_a_recipe",
    "scale_sweep.py": "test_scale_sweep_scores_each_scale_and_records_it",
    "serve_ab.py": "test_load_serve_and_serve_ab_measure_the_in_process_reference",
    "ship_model.py": "test_ship_model_writes_a_model_and_its_entry",
    "sim_one_way.py": "test_sim_one_way_writes_its_figures",
    "sim_success.py": "test_sim_success_writes_its_figures",
}


def bench(script: str, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    """``python benchmarks/SCRIPT ARGS`` from the repository root; fails with its output."""
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / script), *args], cwd=ROOT, capture_output=True,
        text=True, timeout=timeout, env={**os.environ, "OMP_NUM_THREADS": "1"},
    )  # fmt: skip
    assert done.returncode == 0, f"{script} {args}: {done.stdout[-2000:]}{done.stderr[-2000:]}"
    return done


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    return write_tiny_checkpoint(tmp_path_factory.mktemp("bench") / "tiny.pt", 12, seed=0)


def _module(name: str):
    """A benchmark script imported as a module (``benchmarks/`` on the path, as when run)."""
    sys.path.insert(0, str(BENCHMARKS))
    try:
        return __import__(name)
    finally:
        sys.path.remove(str(BENCHMARKS))


def test_every_benchmark_has_a_smoke_test():
    # _results.py is the scripts' shared writer, not a script (tests/test_results_docs.py)
    scripts = {p.name for p in BENCHMARKS.glob("*.py") if not p.name.startswith("_")}
    assert scripts == set(SMOKE), "give each script in benchmarks/ a smoke test here"
    assert all(name in globals() for name in SMOKE.values())
    done = subprocess.run(["bash", "-n", str(BENCHMARKS / "gpu_check.sh")], capture_output=True)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("script", sorted(SMOKE))
def test_help(script):
    assert "usage:" in bench(script, "--help", timeout=120).stdout


def test_cpu_speed_writes_its_figures(tmp_path):
    from test_data_pipeline import write_cornell_fixture

    photos = write_cornell_fixture(tmp_path / "cornell", num=4)
    out = tmp_path / "speed.json"
    bench("cpu_speed.py", "--data", f"cornell:{photos}", "--batch-size", "2", "--json", str(out))
    figures = json.loads(out.read_text())
    assert figures["model"] == "tabletop-small" and figures["num_images"] == 4
    assert figures["images_per_cpu_s"] > 0 and figures["crop_images_per_cpu_s"] > 0


def test_scale_sweep_scores_each_scale_and_records_it(tmp_path, checkpoint):
    from test_data_pipeline import write_cornell_fixture

    photos = write_cornell_fixture(tmp_path / "cornell", num=4)
    out, results = tmp_path / "sweep.json", tmp_path / "accuracy.json"
    bench("scale_sweep.py", "--checkpoint", str(checkpoint), "--data", f"cornell:{photos}@scale=0.5",
          "--json", str(out), "--record", "tiny", "--data-name", "four bars",
          "--results", str(results))  # fmt: skip
    report = json.loads(out.read_text())
    assert [row["scale"] for row in report["rows"]] == [0.5, 1.0, 2.0]
    assert all(row["total"] == 4 and 0 <= row["wilson95"][0] <= row["wilson95"][1] <= 1
               for row in report["rows"])  # fmt: skip
    command = report["command"]
    assert "cornell:CORNELL@scale=0.5" in command and str(tmp_path) not in command
    records = json.loads(results.read_text())["records"]
    assert [r["id"] for r in records] == ["tiny-x0.5", "tiny-x1", "tiny-x2"]


def test_scale_sweep_maps_rectangles_with_the_photo():
    import numpy as np

    from sgdn.data.sample import Sample

    sweep = _module("scale_sweep")
    image = np.full((100, 200, 3), 80, np.uint8)
    rects = np.array([[99.5, 49.5, 0.3, 20.0, 10.0], [190.0, 50.0, 0.0, 16.0, 8.0]])
    sample = Sample("a", image, rects, depth=np.ones((100, 200), np.float32))
    near, lost = sweep.scaled_sample(sample, 2.0)
    assert lost == 1 and near.depth is None  # the one near the edge leaves the image
    np.testing.assert_allclose(near.rectangles, [[99.5, 49.5, 0.3, 40.0, 20.0]])
    far, lost = sweep.scaled_sample(sample, 0.5)
    assert lost == 0 and (far.image[0, 0] == 80).all()  # padded with the table colour
    np.testing.assert_allclose(far.rectangles[1], [144.75, 49.75, 0.0, 8.0, 4.0])


def test_ship_model_writes_a_model_and_its_entry(tmp_path):
    """Re-shipping the shipped model (a shipped file is a checkpoint too) with another point
    score: the same weights, the new decoding in its config, an entry with its sha256."""
    import torch

    from sgdn.checkpoint import load_checkpoint

    source = ROOT / "src" / "sgdn" / "pretrained" / "tabletop-small.pt"
    out = tmp_path / "entry.json"
    bench("ship_model.py", "--checkpoint", str(source), "--name", "tiny", "--summary", "a test",
          "--point-score", "grasp", "--folder", str(tmp_path), "--json", str(out))  # fmt: skip
    entry = json.loads(out.read_text())["tiny"]
    assert entry == json.loads((tmp_path / "registry.json").read_text())["tiny"]
    assert entry["file"] == "tiny.pt" and len(entry["sha256"]) == 64
    shipped, again = load_checkpoint(source), load_checkpoint(tmp_path / "tiny.pt")
    assert again["config"]["detect"]["point_score"] == "grasp"
    assert all(torch.equal(again["model"][k], v) for k, v in shipped["model"].items())


def test_real_photos_recipes_are_configs_of_today():
    real_photos = _module("real_photos")
    config = ROOT / real_photos.CONFIG
    for recipe, (_, overrides) in real_photos.RECIPES.items():
        assert load_config(config, ["model.init_weights=null", *overrides]), recipe
    for data, (_, overrides) in real_photos.DATA.items():
        assert load_config(config, overrides).data.augment, data


def test_real_photos_pools_the_folds_of_a_recipe(tmp_path, monkeypatch):
    """Two folds of ``cornell x2`` on the joint data, training and scoring stubbed: the
    commands carry the recipe, the fold and the start; the row pools the folds by sample set."""
    real_photos = _module("real_photos")
    commands = []

    def run(command, log):  # an eval writes what sgdn eval would: two images, one right
        commands.append(command)
        if "eval" in command:
            per_image = {"pcd0100": True, "0_a1b2": False}
            result = {"accuracy": 0.5, "num_correct": 1, "num_images": 2, "per_image": per_image}
            out = Path(command[command.index("--json") + 1])
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(result))

    monkeypatch.setattr(real_photos, "run", run)
    argv = ["real_photos.py", "--out", str(tmp_path), "--folds", "4", "--fold-ids", "0,1",
            "--data", "joint", "--only", "cornell x2", "--epochs", "3", "--train-seed", "1",
            "--json", str(tmp_path / "rows.json")]  # fmt: skip
    monkeypatch.setattr(sys, "argv", argv)
    assert real_photos.main() == 0
    trains = [c for c in commands if "train" in c]
    assert len(trains) == 2 and len(commands) == 6  # each fold: train, eval object, eval centre
    assert {"data.train_repeats=[2,1]", "model.init_weights=null", "train.seed=1",
            "data.num_folds=4", "data.fold=1", "train.epochs=3"} <= set(trains[1])  # fmt: skip
    (row,) = json.loads((tmp_path / "results.json").read_text())
    assert json.loads((tmp_path / "rows.json").read_text()) == [row]
    assert row["object"]["num_correct"] == 2 and row["object"]["num_images"] == 4
    assert row["object"]["by_source"] == {
        "cornell": {"num_correct": 2, "num_images": 2},
        "jacquard": {"num_correct": 0, "num_images": 2},
    }
    assert "cornell x2, train seed 1" in (tmp_path / "results.md").read_text()


def test_fine_tune_own_splits_each_object_in_halves():
    fine_tune_own = _module("fine_tune_own")
    cornell = {"pcd0100": "mug", "pcd0101": "mug", "pcd0102": "mug", "pcd0103": "pen"}
    tune, test = fine_tune_own.halves([*cornell, "0_jq1", "1_jq1"], cornell)
    assert sorted(tune) == ["0_jq1", "pcd0100", "pcd0103"]
    assert sorted(test) == ["1_jq1", "pcd0101", "pcd0102"]


def test_load_serve_and_serve_ab_measure_the_in_process_reference(checkpoint, monkeypatch):
    """Their levels start services and run for minutes on a shared CPU: here the reference
    both compare against, on two synthetic scenes, and serve_ab's refusal of one variant."""
    import torch

    load_serve = _module("load_serve")
    monkeypatch.setattr(load_serve, "CORNELL", ROOT / "no-such-folder")  # synthetic scenes
    payloads, arrays, kind = load_serve.load_images(limit=2)
    assert len(payloads) == len(arrays) == 2 and "synthetic" in kind
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        detector = load_serve.load_reference(str(checkpoint), arrays, "fp32")
        reference = load_serve.in_process(detector, arrays, payloads, max_batch=2, repeats=2)
    finally:
        torch.set_num_threads(threads)
    assert reference["png_batch_2_images_per_s"] > 0 and reference["latency_ms"]["p95"] > 0
    done = subprocess.run(
        [sys.executable, str(BENCHMARKS / "serve_ab.py"), "--checkpoint", str(checkpoint), "--a", ""],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2 and "give at least --a and --b" in done.stderr


def test_sim_success_writes_its_figures(tmp_path, checkpoint):
    pytest.importorskip("mujoco")
    out = tmp_path / "sim.json"
    bench("sim_success.py", "--checkpoint", str(checkpoint), "--num", "1", "--workers", "1",
          "--json", str(out))  # fmt: skip
    results = json.loads(out.read_text())["results"]
    assert set(results) == {f"{scenes}/{policy}" for scenes, policy in _module("sim_success").RUNS}
    assert all(r["num_trials"] == 1 for r in results.values())


def test_sim_one_way_writes_its_figures(tmp_path, checkpoint):
    pytest.importorskip("mujoco")
    out = tmp_path / "one_way.json"
    bench("sim_one_way.py", "--checkpoint", str(checkpoint), "--num", "1", "--layouts", "1",
          "--workers", "1", "--json", str(out))  # fmt: skip
    report = json.loads(out.read_text())
    assert len(report["trials"]) == 2 and all(
        t["num_trials"] == 1 for t in report["trials"].values()
    )
    assert sum(report["directions"]["mujoco render"].values()) == 1
