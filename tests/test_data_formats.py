"""Dataset loaders (Cornell, Jacquard, SGDN labels), writers and splits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sgdn.data import open_dataset
from sgdn.data.cornell import read_pcd_depth
from sgdn.data.splits import (
    deal_folds,
    image_wise_split,
    make_split,
    object_wise_split,
    read_split,
    split_of,
    write_split,
)
from sgdn.data.synth import SynthConfig, SynthDataset
from sgdn.data.writers import write_dataset

SMALL = SynthConfig(image_size=96, max_objects=2)


def test_jacquard_real_scenes(jacquard_samples):
    data = open_dataset(f"jacquard:{jacquard_samples}")
    assert len(data) == len(list(jacquard_samples.glob("*/*_grasps.txt")))
    image_id = data.image_ids[0]
    truth = data.ground_truth(image_id)
    first = (jacquard_samples / data.object_id(image_id) / f"{image_id}_grasps.txt").read_text()
    x, y, theta, opening, jaw = (float(v) for v in first.splitlines()[0].split(";"))
    assert truth.rectangles[0, :2] == pytest.approx([x, y])
    # Jacquard's theta is clockwise on screen: negated, wrapped mod pi
    assert math.remainder(truth.rectangles[0, 2] + math.radians(theta), math.pi) == pytest.approx(
        0, abs=1e-9
    )
    sample = data[0]
    assert sample.image.shape == (1024, 1024, 3) and sample.depth.dtype == np.float32
    assert sample.object_id == image_id.split("_", 1)[1]
    # grasp centres lie on the object mask
    cx, cy = truth.rectangles[:, 0].astype(int), truth.rectangles[:, 1].astype(int)
    assert sample.mask[cy, cx].mean() > 0.9
    split = make_split(data, "object-wise", seed=1)
    assert not {data.object_id(i) for i in split.train} & {data.object_id(i) for i in split.test}


def _write_pcd(path, points):
    header = (
        f"VERSION .7\nFIELDS x y z rgb index\nSIZE 4 4 4 4 4\nPOINTS {len(points)}\nDATA ascii\n"
    )
    path.write_text(header + "".join(" ".join(str(v) for v in p) + "\n" for p in points))


def test_cornell_depth_from_point_cloud_and_z_file(tmp_path):
    from test_data_pipeline import write_cornell_fixture

    root = write_cornell_fixture(tmp_path / "c", num=4, with_nan=True)
    # point cloud of pcd0100: two measured pixels (index = row * 640 + col)
    _write_pcd(
        root / "01" / "pcd0100.txt",
        [(300, 400, 0, 1.5e7, 5 * 640 + 7), (0, 0, 500, 0, 6 * 640 + 7)],
    )
    depth = read_pcd_depth(root / "01" / "pcd0100.txt", (480, 640))
    assert depth[5, 7] == pytest.approx(0.5) and depth[6, 7] == pytest.approx(0.5)
    with pytest.warns(UserWarning, match="dropped 1"):
        data = open_dataset(f"cornell:{root}")
    assert data.num_dropped_rectangles == 1
    assert data.object_id("pcd0100") is None
    with pytest.raises(ValueError, match="contiguous"):
        make_split(data, "object-wise")
    approx = make_split(data, "object-wise", contiguous=True)
    assert approx.approximate and approx.test == ["pcd0103"]
    (root / "z.txt").write_text("100 7 cup\n100 7 cup\n101 7 cup\n102 8 pen\n103 9 box\n")
    with pytest.warns(UserWarning):
        data = open_dataset(f"cornell:{root}")
    assert data.object_id("pcd0101") == "7" and data[2].object_id == "8"
    split = make_split(data, "object-wise", seed=3)
    assert ("pcd0100" in split.test) == ("pcd0101" in split.test)
    with pytest.raises(ValueError, match=r"z\.txt:1"):
        (root / "z.txt").write_text("abc\n")
        open_dataset(f"cornell:{root}")


def test_write_and_read_back_every_format(tmp_path):
    data = SynthDataset(3, seed=5, cfg=SMALL)
    scenes = [data[i] for i in range(3)]
    sg = open_dataset(f"sgdn:{write_dataset(data, tmp_path / 'sg', 'sgdn')}")
    assert sg.image_ids == data.image_ids
    back = sg[1]
    np.testing.assert_array_equal(back.image, scenes[1].image)
    np.testing.assert_array_equal(back.label.confidence, scenes[1].label.confidence)
    np.testing.assert_allclose(back.rectangles, scenes[1].rectangles, atol=1e-3)
    np.testing.assert_allclose(back.depth, scenes[1].depth)
    np.testing.assert_array_equal(back.mask, scenes[1].mask)
    assert sg.ground_truth(back.image_id).directional
    assert len(open_dataset(f"synth:{tmp_path / 'sg'}")) == 3
    co = open_dataset(f"cornell:{write_dataset(data, tmp_path / 'co', 'cornell')}")
    assert co.image_ids == ["pcd0100", "pcd0101", "pcd0102"]
    assert (tmp_path / "co" / "01" / "pcd0100r.png").exists()
    assert co.object_id("pcd0102") == data.image_ids[2]
    ja = open_dataset(f"jacquard:{write_dataset(data, tmp_path / 'ja', 'jacquard')}")
    assert len(ja) == 3 and b"\r\n" in next((tmp_path / "ja").rglob("*_grasps.txt")).read_bytes()
    for loaded in (co, ja):
        k = loaded.image_ids.index(loaded.image_ids[0])
        rects = loaded.ground_truth(loaded.image_ids[k]).rectangles
        src = next(
            s
            for s in scenes
            if len(s.rectangles)
            and np.allclose(sorted(s.rectangles[:, 0])[:1], sorted(rects[:, 0])[:1], atol=1e-2)
        )
        # every written (symmetric) rectangle is one of the scene's, modulo pi
        for r in rects:
            near = np.hypot(*(src.rectangles[:, :2] - r[:2]).T) < 1e-2
            diff = np.abs(
                np.remainder(src.rectangles[near, 2] - r[2] + math.pi / 2, math.pi) - math.pi / 2
            )
            assert diff.min() < 1e-3


def test_sgdn_folder_errors_and_split_lists(tmp_path):
    with pytest.raises(FileNotFoundError, match="Label.txt"):
        (tmp_path / "empty").mkdir()
        open_dataset(f"sgdn:{tmp_path / 'empty'}")
    root = write_dataset(SynthDataset(4, seed=1, cfg=SMALL), tmp_path / "sg", "sgdn")
    data = open_dataset(f"sgdn:{root}")
    split = make_split(data, "image-wise", seed=2)
    assert len(split.test) == 1 and sorted(split.train + split.test) == sorted(data.image_ids)
    write_split(root, split)
    again = read_split(root, "image-wise")
    assert again.train == split.train and again.test == split.test
    assert open_dataset(f"sgdn:{root}").split_lists["image-wise-test"] == split.test
    (root / "object-wise-test.txt").write_text("nothere\n")
    with pytest.raises(ValueError, match="object-wise-test.txt:1"):
        open_dataset(f"sgdn:{root}")


def test_object_wise_keeps_objects_together():
    ids = [f"i{k}" for k in range(12)]
    objects = ["a", "a", "a", "b", "b", "c", "c", "c", "d", "d", "e", "e"]
    split = object_wise_split(ids, objects, 0.25, seed=4)
    test_objects = {objects[ids.index(i)] for i in split.test}
    assert not test_objects & {objects[ids.index(i)] for i in split.train}
    assert len(split.test) >= 3
    assert object_wise_split(ids, objects, 0.25, seed=4) == split


def test_folds_are_balanced_and_every_image_is_tested_once():
    # hand-dealt: sizes 4, 4, 3, 2, 1 into 2 folds, largest first -> folds of 4+3 and 4+2+1
    assert deal_folds([4, 4, 3, 2, 1], 2) == [0, 1, 0, 1, 1]
    ids = [f"i{k}" for k in range(12)]
    objects = ["a", "a", "a", "b", "b", "c", "c", "c", "d", "d", "e", "e"]
    tested, sizes = [], []
    for fold in range(3):
        split = object_wise_split(ids, objects, seed=1, fold=(fold, 3))
        held = {objects[ids.index(i)] for i in split.test}
        assert not held & {objects[ids.index(i)] for i in split.train}
        assert sorted(split.train + split.test) == sorted(ids) and split.fold == (fold, 3)
        tested += split.test
        sizes.append(len(split.test))
    assert sorted(tested) == sorted(ids)
    assert sorted(sizes) == [3, 4, 5]  # objects of 3, 3, 2, 2, 2 images: 3 | 3 | 2+2, then 2 -> a 3
    images = [image_wise_split(ids, seed=2, fold=(f, 5)).test for f in range(5)]
    assert sorted(sum(images, [])) == sorted(ids) and {len(t) for t in images} == {2, 3}
    with pytest.raises(ValueError, match="fold must be in"):
        object_wise_split(ids, objects, fold=(3, 3))
    with pytest.raises(ValueError, match="num_folds must be between 2 and"):
        object_wise_split(ids, objects, fold=(0, 6))  # five objects


def test_folds_come_from_the_data_config(tmp_path):
    from sgdn.config import DataConfig

    data = open_dataset(
        f"sgdn:{write_dataset(SynthDataset(6, seed=1, cfg=SMALL), tmp_path, 'sgdn')}"
    )
    folds = [split_of(data, DataConfig(split="image-wise", num_folds=3, fold=f)) for f in range(3)]
    assert sorted(sum((s.test for s in folds), [])) == sorted(data.image_ids)
    assert all(len(s.test) == 2 for s in folds)
    with pytest.raises(ValueError, match="data.fold must be in"):
        DataConfig(num_folds=3, fold=3)
    with pytest.raises(ValueError, match="data.num_folds must be an integer >= 2"):
        DataConfig(num_folds=1)


def test_sgdn_image_size_follows_exif_orientation_as_opencv_decodes(tmp_path):
    import cv2
    from PIL import Image

    from sgdn.data.sgdn_format import image_size

    exif = Image.Exif()
    exif[0x0112] = 6  # turned by 90 degrees
    Image.fromarray(np.zeros((40, 60, 3), np.uint8)).save(tmp_path / "a.jpg", exif=exif.tobytes())
    assert (
        image_size(tmp_path / "a.jpg") == cv2.imread(str(tmp_path / "a.jpg")).shape[:2] == (60, 40)
    )
