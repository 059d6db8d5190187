"""DDP under torchrun on CPU (gloo): 2 processes see different data, end with equal weights."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

TESTS = Path(__file__).resolve().parent

SCRIPT = textwrap.dedent(
    """
    import dataclasses, json, os, sys
    import torch
    sys.path.insert(0, {tests!r})
    from test_train import FakeScenes, tiny_config
    from sgdn.train import fit

    out = {out!r}
    cfg = tiny_config(epochs=2)
    start = dataclasses.replace(cfg.model, init_weights={start!r})
    lines = []
    result = fit(dataclasses.replace(cfg, model=start), out + "/run", progress=False,
                 train_dataset=FakeScenes(8), val_dataset=FakeScenes(2, seed=5),
                 log=lines.append)
    rank = int(os.environ["RANK"])
    with open(f"{{out}}/lines_{{rank}}.json", "w") as f:
        json.dump(lines, f)
    weights = torch.cat([p.detach().flatten() for p in result["model"].parameters()])
    torch.save(weights, f"{{out}}/weights_{{rank}}.pt")
    with open(f"{{out}}/seen_{{rank}}.json", "w") as f:
        json.dump(result["seen_indices"], f)
    """
)


@pytest.mark.slow
def test_two_process_gloo_training(tmp_path):
    from sgdn.train import fit
    from test_train import FakeScenes, tiny_config

    data = dict(train_dataset=FakeScenes(4, seed=1), val_dataset=FakeScenes(2, seed=2))
    fit(tiny_config(epochs=1), tmp_path / "start", progress=False, log=lambda _: None, **data)
    start = str(tmp_path / "start" / "checkpoints" / "last.pt")  # both processes start from it
    script = tmp_path / "ddp_train.py"
    script.write_text(SCRIPT.format(tests=str(TESTS), out=str(tmp_path), start=start))
    env = dict(os.environ, OMP_NUM_THREADS="1", GLOO_SOCKET_IFNAME="lo")
    env.pop("WORLD_SIZE", None)
    command = [
        sys.executable, "-m", "torch.distributed.run", "--standalone",
        "--nproc_per_node=2", str(script),
    ]  # fmt: skip
    done = subprocess.run(command, env=env, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    seen = [json.loads((tmp_path / f"seen_{r}.json").read_text()) for r in (0, 1)]
    for epoch in range(2):
        assert len(seen[0][epoch]) == len(seen[1][epoch]) == 4
        assert not set(seen[0][epoch]) & set(seen[1][epoch])  # disjoint shares of the data
    assert seen[0][0] != seen[0][1]  # reshuffled per epoch
    w0, w1 = (torch.load(tmp_path / f"weights_{r}.pt") for r in (0, 1))
    assert torch.equal(w0, w1)
    assert (tmp_path / "run" / "checkpoints" / "last.pt").is_file()  # rank 0 wrote the run
    assert len((tmp_path / "run" / "metrics.csv").read_text().splitlines()) == 3
    lines = [json.loads((tmp_path / f"lines_{r}.json").read_text()) for r in (0, 1)]
    assert f"network weights from {start}" in lines[0]
    assert lines[1] == []  # the other process says nothing: every line once, not once a process
