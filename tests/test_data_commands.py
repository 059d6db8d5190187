"""The data commands: sgdn synth, sgdn relabel, sgdn bench-data."""

from __future__ import annotations

import json

import numpy as np

from sgdn.cli import main
from sgdn.data import open_dataset


def test_synth_then_relabel(tmp_path):
    out = tmp_path / "scenes"
    assert main(["synth", "--out", str(out), "--num", "3", "--seed", "2", "--size", "96"]) == 0
    data = open_dataset(f"sgdn:{out}")
    assert len(data) == 3
    assert (
        main(
            [
                "synth",
                "--out",
                str(tmp_path / "co"),
                "--num",
                "2",
                "--size",
                "96",
                "--format",
                "cornell",
                "--types",
                "bar,disc",
            ]
        )
        == 0
    )
    assert (tmp_path / "co" / "01" / "pcd0101cpos.txt").exists()
    assert main(["synth", "--out", str(tmp_path / "x"), "--num", "1", "--types", "banana"]) == 2
    # rectangles + masks: symmetric Cornell-style rectangles become feasible directions
    relabelled = tmp_path / "relabelled"
    assert (
        main(["relabel", "--data", f"sgdn:{out}", "--out", str(relabelled), "--source", "masks"])
        == 0
    )
    back = open_dataset(f"sgdn:{relabelled}")
    assert len(back) == 3 and back[0].label.num_pixels > 0
    assert (
        main(
            [
                "relabel",
                "--data",
                f"cornell:{tmp_path / 'co'}",
                "--out",
                str(tmp_path / "r2"),
                "--source",
                "rectangles",
            ]
        )
        == 0
    )
    r2 = open_dataset(f"sgdn:{tmp_path / 'r2'}")
    label = r2[0].label
    slots = np.isfinite(label.angles).sum(axis=0)
    assert np.all(slots[label.confidence > 0] >= 2)  # parallel-jaw: both directions


def test_bench_data_json(tmp_path):
    out = tmp_path / "bench.json"
    assert main(["bench-data", "--num", "4", "--size", "64", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["samples_per_s_per_worker"] > 0
    assert result["bytes_per_sample"] == 64 * 64 * (3 + 1 + 8 + 1 + 2) + 24 + 8
