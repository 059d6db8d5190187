"""Inference precision: the automatic choice, bf16 and int8 (ONNX Runtime) against fp32."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from conftest import write_tiny_checkpoint
from sgdn.cli import main
from sgdn.detect.detector import GraspDetector
from sgdn.runtime import DTYPES, cpu_capabilities, resolve_dtype


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return write_tiny_checkpoint(tmp_path_factory.mktemp("precision") / "tiny.pt", 12, seed=5)


@pytest.fixture(scope="module")
def images():
    from sgdn.data.synth import SynthConfig, SynthDataset

    scenes = SynthDataset(6, 11, SynthConfig(image_size=96))
    return [scenes[i].image for i in range(len(scenes))]


def test_auto_is_bf16_exactly_where_the_cpu_computes_it_natively():
    capabilities = cpu_capabilities()
    assert {"name", "flags", "native_bf16", "native_int8", "torch_capability"} <= set(capabilities)
    expected = "bf16" if capabilities["native_bf16"] else "fp32"
    assert resolve_dtype("auto", torch.device("cpu")) == expected
    assert [resolve_dtype(d, torch.device("cpu")) for d in DTYPES[1:]] == list(DTYPES[1:])
    with pytest.raises(ValueError, match="dtype must be one of"):
        resolve_dtype("int4", torch.device("cpu"))


def _maps(detector, images):
    batch, _ = detector.preprocess(images)
    outputs = detector.network(batch)
    return [t.float().numpy() for t in outputs]


def test_bf16_network_agrees_with_fp32(checkpoint, images):
    fp32 = GraspDetector.from_checkpoint(checkpoint, dtype="fp32")
    bf16 = GraspDetector.from_checkpoint(checkpoint, dtype="bf16")
    assert bf16.dtype == "bf16" and bf16.channels_last and not fp32.channels_last
    for a, b in zip(_maps(fp32, images), _maps(bf16, images), strict=True):
        scale = np.abs(a).max() + 1e-6
        assert np.abs(a - b).max() / scale < 0.05  # bf16 keeps ~3 significant digits
    assert len(bf16.detect(images)) == len(images)


def test_int8_onnx_export_runs_with_the_same_api(checkpoint, images, tmp_path, capsys):
    out = tmp_path / "tiny.int8.onnx"
    args = ["export", "--checkpoint", checkpoint, "--format", "onnx", "--out", out,
            "--quantize", "int8", "--calibration", "synth:8:3:96", "--calibration-images", "8"]  # fmt: skip
    assert main([str(a) for a in args]) == 0
    assert "calibrated on 8 images" in capsys.readouterr().out
    assert [p.name for p in tmp_path.iterdir()] == [out.name]  # no hidden fp32 model, no .data
    int8 = GraspDetector.from_checkpoint(out)
    fp32 = GraspDetector.from_checkpoint(checkpoint, dtype="fp32")
    assert (int8.backend, int8.dtype) == ("onnxruntime", "int8")
    assert int8.base_px == fp32.base_px and int8.input_size == fp32.input_size
    for a, b in zip(_maps(fp32, images), _maps(int8, images), strict=True):
        correlation = np.corrcoef(a.ravel(), b.ravel())[0, 1]
        assert correlation > 0.9, correlation
    detection = int8.detect(images[0], top_k=3)
    assert detection.image_size == images[0].shape[:2]
    _heads_stay_float(out)
    _convolutions_run_int8(out, float_convs=6)
    with pytest.raises(ValueError, match="int8 ONNX model; it cannot run bf16"):
        GraspDetector.from_checkpoint(out, dtype="bf16")
    with pytest.raises(ValueError, match="int8 runs a quantised ONNX model"):
        GraspDetector.from_checkpoint(checkpoint, dtype="int8")


def test_fp32_onnx_equals_torch_and_eval_reports_the_dtype(checkpoint, images, tmp_path):
    onnx_path = tmp_path / "tiny.onnx"
    assert (
        main(
            ["export", "--checkpoint", str(checkpoint), "--format", "onnx", "--out", str(onnx_path)]
        )
        == 0
    )
    runtime = GraspDetector.from_checkpoint(onnx_path)
    torch_fp32 = GraspDetector.from_checkpoint(checkpoint, dtype="fp32")
    for a, b in zip(_maps(torch_fp32, images), _maps(runtime, images), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-4)
    out = tmp_path / "eval.json"
    for model, dtype in ((checkpoint, "bf16"), (onnx_path, "auto")):
        args = ["eval", "--checkpoint", str(model), "--data", "synth:4:0:64", "--split", "all",
                "--dtype", dtype, "--json", str(out)]  # fmt: skip
        assert main(args) == 0
        assert json.loads(out.read_text())["dtype"] == ("bf16" if dtype == "bf16" else "fp32")


def test_bench_runs_every_supported_precision_side_by_side(checkpoint, tmp_path, capsys):
    out = tmp_path / "bench.json"
    args = ["bench", "--checkpoint", str(checkpoint), "--dtype", "all", "--batch-sizes", "1",
            "--warmup", "1", "--iterations", "2", "--image-size", "96x128", "--json", str(out)]  # fmt: skip
    assert main(args) == 0
    rows = json.loads(out.read_text())["results"]
    expected = {"fp32", "bf16"} if cpu_capabilities()["native_bf16"] else {"fp32"}
    assert {r["dtype"] for r in rows} == expected
    assert "flags" in capsys.readouterr().out


def test_bench_of_a_config_takes_overrides_and_quantises_its_random_weights(tmp_path, capsys):
    config = Path(__file__).resolve().parents[1] / "configs" / "cpu_small.yaml"
    out = tmp_path / "bench.json"
    args = ["bench", "--config", str(config), "--dtype", "all", "--calibration", "synth:4:5:64",
            "--batch-sizes", "1", "--warmup", "0", "--iterations", "1", "--image-size", "48x48",
            "--json", str(out), "model.input_size=48", "model.num_angle_bins=12"]  # fmt: skip
    assert main(args) == 0
    report = json.loads(out.read_text())
    assert "int8" in {r["dtype"] for r in report["results"]}
    assert {r.get("float_heads") for r in report["results"] if r["dtype"] == "int8"} == {"all"}
    assert report["input_size"] == 48 and report["model"]["num_angle_bins"] == 12
    assert main(["bench", "--checkpoint", "x.pt", "model.input_size=48"]) == 2
    assert "go with --config" in capsys.readouterr().err


def test_int8_with_float_last_head_convs_quantises_the_first_ones(checkpoint, tmp_path, capsys):
    import onnx

    from sgdn.detect.export import export_checkpoint, head_nodes

    out = tmp_path / "tiny.last.onnx"
    args = ["export", "--checkpoint", checkpoint, "--format", "onnx", "--out", out, "--quantize",
            "int8", "--calibration", "synth:8:3:96", "--calibration-images", "4",
            "--float-heads", "last"]  # fmt: skip
    assert main([str(a) for a in args]) == 0
    assert "float heads: last" in capsys.readouterr().out
    model = onnx.load(str(out))
    last = set(head_nodes(model, last_conv_only=True))
    assert (
        sorted(n.op_type for n in model.graph.node if n.name in last)
        == ["Conv"] * 3 + ["Resize"] * 3
    )
    _convolutions_run_int8(out, float_convs=3)
    with pytest.raises(ValueError, match="--float-heads must be one of all, last"):
        export_checkpoint(
            checkpoint, "onnx", out, quantize="int8", calibration=[], float_heads="mid"
        )


def _convolutions_run_int8(path, float_convs: int):
    """ONNX Runtime's optimised graph runs every convolution as ``QLinearConv`` except the
    ``float_convs`` kept float (with int8 activations most convolutions stayed float on x86)."""
    import onnx
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.optimized_model_filepath = str(Path(path).with_suffix(".optimised.onnx"))
    onnxruntime.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
    ops = [n.op_type for n in onnx.load(options.optimized_model_filepath).graph.node]
    assert ops.count("QLinearConv") > 0
    assert sum(op in ("Conv", "FusedConv") for op in ops) == float_convs, sorted(set(ops))


def _heads_stay_float(path):
    """The backbone and decoder are quantised, the three heads (2 convs each) are not."""
    import onnx

    from sgdn.detect.export import head_nodes

    model = onnx.load(str(path))
    heads = set(head_nodes(model))
    convs = [n for n in model.graph.node if n.name in heads and n.op_type == "Conv"]
    assert len(convs) == 6
    producer = {name: n for n in model.graph.node for name in n.output}
    for conv in convs:  # float weights: no DequantizeLinear gives a head conv its weights
        weights = producer.get(conv.input[1])
        assert weights is None or weights.op_type != "DequantizeLinear", conv.name
    assert any(n.op_type == "QuantizeLinear" for n in model.graph.node)
