"""Real photos: the object crop, the common image scale, object-id lists, joined datasets, the
decode-and-resize cache, frozen backbone stages and the tabletop look of synthetic scenes.

The crop is also checked on the real Cornell and Jacquard samples of ../shared (skipped
cleanly without them): it must keep every labelled grasp inside the crop more often than the
image centre does.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from sgdn.data.crops import clamp_center, eval_affine, image_scale, object_center
from sgdn.data.sample import Sample


def _table_photo() -> np.ndarray:
    """A white table (with a lighting ramp) on a dark floor, a dark gap under a white wall at
    the top, and a black object right of the table's centre: a Cornell photo in miniature."""
    image = np.full((120, 160, 3), 40, np.uint8)  # dark floor
    ramp = np.linspace(200, 235, 110).astype(np.uint8)
    image[30:115, 5:115] = ramp[None, :110, None]  # the table
    image[0:25, 5:115] = 230  # a white wall behind it, a dark gap between
    image[60:75, 70:100] = 15  # the object
    return image


def test_object_center_finds_the_object_not_the_floor():
    x, y = object_center(_table_photo())
    assert abs(x - 84.5) < 2 and abs(y - 67) < 2


def test_object_center_uses_the_table_plane_from_depth():
    rows, cols = np.mgrid[0:120, 0:160]
    depth = (0.8 + 0.001 * rows).astype(np.float32)  # a tilted table
    depth[20:40, 30:50] -= 0.05  # a box 5 cm high
    image = np.full((120, 160, 3), 128, np.uint8)  # no colour contrast at all
    x, y = object_center(image, depth)
    assert abs(x - 39.5) < 1.5 and abs(y - 29.5) < 1.5


def test_image_scale_brings_images_to_a_common_long_side():
    assert image_scale((480, 640, 3), 0.75, 640) == pytest.approx(0.75)
    assert image_scale((1024, 1024), 0.75, 640) == pytest.approx(0.75 * 0.625)
    assert image_scale((1024, 1024), 0.5) == 0.5
    affine = eval_affine(np.zeros((1024, 1024, 3), np.uint8), 64, "center", 0.5, long_side=512)
    assert math.hypot(*affine[:, 0]) == pytest.approx(0.25)


def _crop_covers(spec: str, crop: str, window: float) -> float:
    from sgdn.data import open_dataset

    dataset = open_dataset(spec)
    covered = []
    for i in range(len(dataset)):
        sample = dataset[i]
        h, w = sample.image.shape[:2]
        centre = ((w - 1) / 2, (h - 1) / 2)
        if crop == "object":
            centre = object_center(sample.image, sample.depth)
        centre = clamp_center(centre, sample.image.shape, int(window), 1.0)
        inside = np.abs(np.asarray(sample.rectangles)[:, :2] - centre) < window / 2 - 10
        covered.append(bool(inside.all()))
    return float(np.mean(covered))


def test_object_crop_keeps_every_cornell_grasp_in_view(cornell_samples):
    spec = f"cornell:{cornell_samples}"
    # 300 original pixels: tabletop_small's 224 px crop at scale 0.75
    assert _crop_covers(spec, "object", 300) == 1.0
    assert _crop_covers(spec, "center", 300) < 1.0


def test_object_crop_on_jacquard_is_no_worse_than_the_centre(jacquard_samples):
    spec = f"jacquard:{jacquard_samples}"
    assert _crop_covers(spec, "object", 700) >= _crop_covers(spec, "center", 700)


def test_object_ids_file_makes_an_object_wise_split(tmp_path):
    from sgdn.config import DataConfig
    from sgdn.data.dataset import InMemoryDataset
    from sgdn.data.splits import read_object_ids, split_of

    samples = [Sample(f"img{i}", np.zeros((4, 4, 3), np.uint8), np.zeros((0, 5))) for i in range(8)]
    listing = tmp_path / "objects.txt"
    listing.write_text("# image object\n" + "".join(f"img{i} obj{i // 2}\n" for i in range(8)))
    assert read_object_ids(listing)["img5"] == "obj2"
    cfg = DataConfig(split="object-wise", object_ids=str(listing))
    split = split_of(InMemoryDataset(samples), cfg)
    objects = {int(i[3:]) // 2 for i in split.test}
    assert objects.isdisjoint({int(i[3:]) // 2 for i in split.train})
    listing.write_text("img0 a\nimg0 b\n")
    with pytest.raises(ValueError, match="two objects"):
        read_object_ids(listing)


def test_joined_specs_and_subsets():
    from sgdn.data import open_dataset
    from sgdn.data.dataset import ConcatDataset, Subset
    from sgdn.data.spec import split_specs

    assert split_specs("cornell:/a+b+jacquard:/c") == ["cornell:/a+b", "jacquard:/c"]
    joined = open_dataset("synth:2:0:64+synth:3:1:64")
    assert isinstance(joined, ConcatDataset) and len(joined) == 5 and joined.name == "synth+synth"
    assert joined[3].image_id == joined.image_ids[3] == "synth_1_000001"
    part = Subset(joined, [4, 0])
    assert part.image_ids == ["synth_1_000002", "synth_0_000000"]
    assert part.cache_key(0) == joined.cache_key(4) != joined.cache_key(0)
    with pytest.raises(ValueError, match="share image ids"):
        open_dataset("synth:2:0:64+synth:2:0:64")


def test_resized_cache_decodes_once_and_keys_on_scale(tmp_path):
    from sgdn.data import open_dataset
    from sgdn.data.cache import ResizedCache

    dataset = open_dataset("synth:2:0:96")
    cache = ResizedCache(dataset, tmp_path, 0.5, None)
    first = cache[1]
    assert first.image.shape == (48, 48, 3) and first.depth is None
    assert len(list(tmp_path.glob("*.npz"))) == 2 - 1
    again = cache[1]  # from the file
    np.testing.assert_array_equal(first.image, again.image)
    np.testing.assert_array_equal(first.label.confidence, again.label.confidence)
    np.testing.assert_allclose(
        again.rectangles[:, :2], dataset[1].rectangles[:, :2] * 0.5, atol=0.3
    )
    assert again.image_id == dataset.image_ids[1] and again.directional
    other = ResizedCache(dataset, tmp_path, 0.25, None)
    assert other.entry(1) != cache.entry(1) and other[1].image.shape == (24, 24, 3)


def test_resized_cache_stores_region_labels_made_from_rectangles(tmp_path):
    from sgdn.data.cache import ResizedCache
    from sgdn.data.dataset import InMemoryDataset
    from sgdn.data.labels import RegionRule, label_from_rectangles

    rect = np.array([[40.0, 30.0, 0.3, 20.0, 10.0]])
    sample = Sample("r", np.zeros((60, 80, 3), np.uint8), rect)
    dataset = InMemoryDataset([sample])
    dataset.cache_key = lambda index: "one rectangle"
    rule = RegionRule(opening_fraction=0.3)
    cached = ResizedCache(dataset, tmp_path, 0.5, None, rule)[0]
    assert cached.label is not None and not cached.directional
    expected = label_from_rectangles(cached.rectangles, (30, 40), False, rule)
    np.testing.assert_array_equal(cached.label.confidence, expected.confidence)
    assert ResizedCache(dataset, tmp_path, 0.5, None).entry(0) != ResizedCache(
        dataset, tmp_path, 0.5, None, rule
    ).entry(0)


def test_frozen_stages_keep_weights_and_statistics():
    from sgdn.model import build_backbone

    backbone = build_backbone("resnet18", 16, frozen_stages=2)  # the stem and layer1
    frozen = {n for n, p in backbone.body.named_parameters() if not p.requires_grad}
    assert frozen and all(n.startswith(("conv1", "bn1", "layer1")) for n in frozen)
    backbone.train()
    assert not backbone.body.bn1.training and backbone.body.layer2[0].bn1.training
    before = backbone.body.bn1.running_mean.clone()
    backbone(torch.rand(2, 3, 64, 64))
    torch.testing.assert_close(backbone.body.bn1.running_mean, before)
    with pytest.raises(ValueError, match="frozen_stages must be 0..5"):
        build_backbone("resnet18", 16, frozen_stages=6)


def test_tabletop_synthetic_scenes_keep_exact_labels(tmp_path):
    from sgdn.data import open_dataset
    from sgdn.data.synth import SynthConfig, generate_scene
    from sgdn.data.writers import write_dataset

    plain = generate_scene(5, SynthConfig(image_size=96))
    again = generate_scene(5, SynthConfig(image_size=96))
    np.testing.assert_array_equal(plain.image, again.image)  # plain scenes are unchanged
    scenes = open_dataset("synth:3:2:96:tabletop")
    assert scenes[0].label.num_pixels > 0 and scenes[0].image.std() > 5
    folder = write_dataset(scenes, tmp_path / "t", "sgdn")
    written = open_dataset(f"synth:{folder}")
    np.testing.assert_array_equal(written[1].label.confidence, scenes[1].label.confidence)
    np.testing.assert_array_equal(written[1].image, scenes[1].image)
    with pytest.raises(ValueError, match="style"):
        SynthConfig(style="photo")
