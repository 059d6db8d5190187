"""``sgdn model-summary`` and ``sgdn train`` on the command line."""

from __future__ import annotations

import json
from pathlib import Path

from sgdn.cli import main

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def test_model_summary_json(tmp_path, capsys):
    out = tmp_path / "summary.json"
    code = main(["model-summary", "--config", str(CONFIGS / "cpu_small.yaml"), "--json", str(out)])
    assert code == 0
    summary = json.loads(out.read_text())
    assert summary["feature_shape"] == [1, 80, 80, 80]  # cpu_small: 64 + 16 maps at stride 4
    assert summary["output_shapes"] == {
        "confidence": [1, 2, 320, 320],
        "angle": [1, 36, 320, 320],
        "width": [1, 1, 320, 320],
    }
    assert summary["parameters"] > 1e6
    assert "parameters:" in capsys.readouterr().out


def test_model_summary_rejects_bad_sizes(capsys):
    args = ["model-summary", "--config", str(CONFIGS / "cpu_small.yaml"), "--input-size", "300"]
    assert main(args) == 2
    assert "304x304" in capsys.readouterr().err


def test_train_needs_data_and_a_resumable_run(tmp_path, capsys):
    assert main(["train", "--config", str(CONFIGS / "cpu_small.yaml"), "--out", str(tmp_path)]) == 2
    assert "data.spec" in capsys.readouterr().err
    assert main(["train", "--resume", str(tmp_path)]) == 2
    assert "config" in capsys.readouterr().err
    (tmp_path / "config.yaml").write_text("name: x\n")
    assert main(["train", "--resume", str(tmp_path)]) == 2
    assert "last.pt" in capsys.readouterr().err
