"""GraspTargetDataset: compact targets, default collate, worker processes."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sgdn.config import AugmentConfig
from sgdn.data import open_dataset
from sgdn.data.pipeline import GraspTargetDataset
from sgdn.data.transforms import build_eval_transform, build_train_transform


def write_cornell_fixture(root, num=3, size=(120, 160), with_nan=False):
    """Tiny Cornell-layout folder: 01/pcd01XXr.png with one horizontal positive rectangle."""
    import cv2

    folder = root / "01"
    folder.mkdir(parents=True)
    for k in range(num):
        image_id = f"pcd01{k:02d}"
        image = np.full((*size, 3), 90, np.uint8)
        cx, cy = 60 + 10 * k, 60
        image[cy - 8 : cy + 9, cx - 25 : cx + 26] = (200, 60, 60)
        cv2.imwrite(str(folder / f"{image_id}r.png"), image[..., ::-1])
        # opening along y (vertical, across the bar), jaw along x
        corners = [(cx, cy - 15), (cx, cy + 15), (cx + 10, cy + 15), (cx + 10, cy - 15)]
        lines = [f"{x} {y}" for x, y in corners]
        if k == 0 and with_nan:
            lines += ["NaN NaN", "1 2", "3 4", "5 6"]
        (folder / f"{image_id}cpos.txt").write_text("\n".join(lines) + "\n")
        (folder / f"{image_id}cneg.txt").write_text("")
    return root


def test_items_follow_the_contract(tmp_path):
    dataset = open_dataset(f"cornell:{write_cornell_fixture(tmp_path / 'c')}")
    train = GraspTargetDataset(dataset, build_train_transform(AugmentConfig(crop_size=64)))
    item = train[1]
    assert item["image"].dtype == torch.uint8 and item["image"].shape == (3, 64, 64)
    assert item["confidence"].dtype == torch.uint8 and item["confidence"].shape == (64, 64)
    assert item["angles"].dtype == torch.float16 and item["angles"].shape == (4, 64, 64)
    assert item["any_angle"].dtype == torch.bool and item["width"].dtype == torch.float16
    assert item["affine"].dtype == torch.float32 and item["affine"].shape == (2, 3)
    assert item["index"].dtype == torch.int64 and int(item["index"]) == 1
    on = item["confidence"].bool()
    assert on.sum() > 20
    # both directions of a parallel-jaw rectangle, pi apart
    a = item["angles"][:2][:, on].float()
    gap = torch.remainder(a[1] - a[0], 2 * math.pi)
    assert torch.allclose(gap, torch.full_like(gap, math.pi), atol=0.01)
    zoom = math.sqrt(abs(np.linalg.det(item["affine"][:, :2].double().numpy())))
    assert item["width"][on].float().mean().item() == pytest.approx(30.0 * zoom, rel=0.02)


def test_default_collate_with_workers_and_indices(tmp_path):
    dataset = open_dataset(f"cornell:{write_cornell_fixture(tmp_path / 'c')}")
    data = GraspTargetDataset(dataset, build_eval_transform(64), indices=[2, 0])
    loader = torch.utils.data.DataLoader(data, batch_size=2, num_workers=2)
    (batch,) = list(loader)
    assert batch["image"].shape == (2, 3, 64, 64) and batch["angles"].shape == (2, 4, 64, 64)
    assert batch["index"].tolist() == [2, 0]
    assert dataset.image_ids[int(batch["index"][0])] == "pcd0102"
    # eval crop is the image centre: no randomness, the same bytes every time
    again = data[0]
    assert torch.equal(again["image"], batch["image"][0])
    with pytest.raises(IndexError):
        GraspTargetDataset(dataset, build_eval_transform(64), indices=[5])


FORK_AFTER_CV2 = """
import cv2, numpy as np, torch
from sgdn.data import open_dataset
from sgdn.data.pipeline import GraspTargetDataset
from sgdn.data.transforms import build_eval_transform
cv2.setNumThreads(2)
cv2.resize(np.zeros((2000, 2000, 3), np.uint8), (1500, 1500))  # cv2's thread pool has run
data = GraspTargetDataset(open_dataset("cornell:" + {root!r}), build_eval_transform(64))
(batch,) = list(torch.utils.data.DataLoader(data, batch_size=3, num_workers=2))
assert cv2.getNumThreads() == 2, cv2.getNumThreads()  # the parent's own count is kept
print(tuple(batch["image"].shape))
"""


def test_forked_workers_after_cv2_ran_in_the_parent_do_not_hang(tmp_path):
    """A user's own DataLoader forked after cv2 ran multi-threaded: its workers set cv2 to one
    thread, which waited forever on the parent's pool threads before the pool was stopped
    around forks (in a subprocess, so a hang fails the test instead of stopping the suite)."""
    import subprocess
    import sys

    root = str(write_cornell_fixture(tmp_path / "c"))
    run = subprocess.run(
        [sys.executable, "-c", FORK_AFTER_CV2.format(root=root)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-2000:]
    assert run.stdout.strip() == "(3, 3, 64, 64)"
