"""Image-wise and object-wise train/test splits (paper: 75 % / 25 %), seeded, as text lists.

* image-wise: image ids shuffled with ``seed``, the last ``test_fraction`` are the test set;
* none: every image trains, and validation sees the same images (a final model trained on
  all the data there is; its validation accuracy is then a training-set number);
* object-wise: object ids shuffled with ``seed``; whole objects go to the test set until it
  holds at least ``test_fraction`` of the images. Needs every image's object id
  (``dataset.object_id(image_id)``: Cornell's z.txt, Jacquard's folder hash, ...). Without
  them it is refused, unless ``contiguous=True`` asks for the **approximation** the popular
  public code calls "object-wise": the first 75 % of the images in id order train, the rest
  test (neighbouring Cornell images tend to show the same object, but not always).

Folds (cross-validation, ``num_folds`` K and ``fold`` i): instead of one test fraction, the
images (image-wise) or whole objects (object-wise), shuffled with ``seed``, are dealt into K
folds of near-equal image counts (objects with the most images first, each to the fold with the
fewest images so far); fold i is the test set and the other K - 1 train. Over i = 0 .. K - 1
every image is tested exactly once, by a model that never saw it (or its object).

A split is written as two plain-text files ``<name>-train.txt`` and ``<name>-test.txt``, one
image id per line (the naming of the SGDN authors' lists), so a result can name its split.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sgdn.io import atomic_write_text, read_text_file

SPLIT_KINDS = ("image-wise", "object-wise", "none")


@dataclass(frozen=True)
class Split:
    """Train and test image ids, and how they were made."""

    train: list[str]
    test: list[str]
    kind: str = "image-wise"
    seed: int = 0
    approximate: bool = False  # True for the contiguous "object-wise" approximation
    fold: tuple[int, int] | None = None  # (i, K): fold i of K is the test set

    def indices(self, dataset) -> tuple[list[int], list[int]]:
        """Positions of the train and test ids in ``dataset.image_ids``."""
        where = {image_id: i for i, image_id in enumerate(dataset.image_ids)}
        missing = [i for i in self.train + self.test if i not in where]
        if missing:
            raise ValueError(
                f"split names {len(missing)} images not in the dataset, e.g. {missing[:3]}"
            )
        return [where[i] for i in self.train], [where[i] for i in self.test]


def deal_folds(sizes, num_folds: int, seed: int = 0) -> list[int]:
    """The fold of each group (an image, or an object with ``sizes[j]`` images): largest groups
    first (equal sizes in the order of a ``seed`` permutation), each to the fold with the fewest
    images so far (the lowest index on ties)."""
    sizes = list(sizes)
    if not 2 <= num_folds <= len(sizes):
        raise ValueError(
            f"num_folds must be between 2 and the number of groups ({len(sizes)}), got {num_folds}"
        )
    filled = [0] * num_folds
    fold_of = [0] * len(sizes)
    order = sorted(np.random.default_rng(seed).permutation(len(sizes)), key=lambda j: -sizes[j])
    for j in order:
        target = int(np.argmin(filled))
        fold_of[j] = target
        filled[target] += sizes[j]
    return fold_of


def _fold_members(groups: list, sizes: list[int], fold: tuple[int, int], seed: int) -> set:
    """The groups (images or objects, with ``sizes[j]`` images each) that :func:`deal_folds`
    deals into fold ``fold[0]`` of ``fold[1]``."""
    index, count = fold
    if not 0 <= index < count:
        raise ValueError(f"fold must be in [0, num_folds={count}), got {index}")
    fold_of = deal_folds(sizes, count, seed)
    return {g for g, f in zip(groups, fold_of, strict=True) if f == index}


def image_wise_split(
    image_ids, test_fraction: float = 0.25, seed: int = 0, fold: tuple[int, int] | None = None
) -> Split:
    ids = list(image_ids)
    if fold is not None:
        test = _fold_members(ids, [1] * len(ids), fold, seed)
        return Split(
            [i for i in ids if i not in test], [i for i in ids if i in test],
            "image-wise", seed, fold=fold,
        )  # fmt: skip
    _check_fraction(test_fraction, len(ids))
    order = np.random.default_rng(seed).permutation(len(ids))
    num_test = max(1, int(round(test_fraction * len(ids))))
    test = {ids[i] for i in order[-num_test:]}
    return Split(
        [i for i in ids if i not in test], [i for i in ids if i in test], "image-wise", seed
    )


def object_wise_split(
    image_ids,
    object_ids,
    test_fraction: float = 0.25,
    seed: int = 0,
    contiguous: bool = False,
    fold: tuple[int, int] | None = None,
) -> Split:
    """Object-wise split (module docstring); ``object_ids[i]`` belongs to ``image_ids[i]``;
    ``fold`` (i, K): the objects of fold i of K are held out instead of ``test_fraction``."""
    ids, objects = list(image_ids), list(object_ids)
    _check_fraction(test_fraction, len(ids))
    if any(o is None for o in objects):
        if not contiguous:
            unknown = sum(o is None for o in objects)
            raise ValueError(
                f"{unknown} of {len(ids)} images have no object id, so a true object-wise split "
                "is impossible: for Cornell provide z.txt, or name each image's object with "
                "data.object_ids=FILE (lines '<image id> <object id>'), or split by image "
                "(data.split=image-wise); from Python, make_split(..., contiguous=True) gives "
                "the contiguous approximation"
            )
        if fold is not None:
            raise ValueError("folds need every image's object id (no contiguous approximation)")
        ordered = sorted(ids)
        cut = len(ordered) - max(1, int(round(test_fraction * len(ordered))))
        return Split(ordered[:cut], ordered[cut:], "object-wise", seed, approximate=True)
    unique = sorted(set(objects))
    per_object: dict[str, int] = {}
    for o in objects:
        per_object[o] = per_object.get(o, 0) + 1
    if fold is not None:
        held = _fold_members(unique, [per_object[o] for o in unique], fold, seed)
        train = [i for i, o in zip(ids, objects, strict=True) if o not in held]
        test = [i for i, o in zip(ids, objects, strict=True) if o in held]
        return Split(train, test, "object-wise", seed, fold=fold)
    order = np.random.default_rng(seed).permutation(len(unique))
    test_objects: set[str] = set()
    num_test = 0
    for k in order:
        if num_test >= test_fraction * len(ids):
            break
        test_objects.add(unique[k])
        num_test += per_object[unique[k]]
    if len(test_objects) == len(unique):
        raise ValueError(
            f"only {len(unique)} objects: cannot hold out {test_fraction:.0%} by object"
        )
    train = [i for i, o in zip(ids, objects, strict=True) if o not in test_objects]
    test = [i for i, o in zip(ids, objects, strict=True) if o in test_objects]
    return Split(train, test, "object-wise", seed)


def make_split(
    dataset,
    kind: str = "image-wise",
    test_fraction: float = 0.25,
    seed: int = 0,
    contiguous=False,
    object_ids: dict[str, str] | None = None,
    fold: tuple[int, int] | None = None,
) -> Split:
    """Split a :class:`~sgdn.data.dataset.GraspDataset` (``image_ids``; ``object_id(image_id)``,
    None when unknown, for object-wise). ``object_ids`` (image id -> object id, e.g. from
    :func:`read_object_ids`) names the objects of the images it lists, before the dataset's.
    ``fold`` (i, K): fold i of K is the test set (module docstring)."""
    if kind == "image-wise":
        return image_wise_split(dataset.image_ids, test_fraction, seed, fold)
    if kind == "none":
        return Split(list(dataset.image_ids), list(dataset.image_ids), "none", seed)
    if kind == "object-wise":
        known = object_ids or {}
        objects = [known.get(i) or dataset.object_id(i) for i in dataset.image_ids]
        return object_wise_split(dataset.image_ids, objects, test_fraction, seed, contiguous, fold)
    raise ValueError(f"split kind must be one of {SPLIT_KINDS}, got {kind!r}")


def split_of(dataset, data_cfg, kind: str | None = None) -> Split:
    """The split an experiment's ``data`` section makes of ``dataset`` (:class:`sgdn.config.
    DataConfig`: ``split``, ``test_fraction``, ``split_seed``, ``object_ids``, ``num_folds`` and
    ``fold``); ``kind`` replaces its ``split``, e.g. to score an image-wise model on its
    object-wise held-out images."""
    kind = data_cfg.split if kind is None else kind
    objects = read_object_ids(data_cfg.object_ids) if data_cfg.object_ids else None
    fold = (data_cfg.fold, data_cfg.num_folds) if data_cfg.num_folds else None
    return make_split(
        dataset, kind, data_cfg.test_fraction, data_cfg.split_seed, object_ids=objects, fold=fold
    )


def read_object_ids(path: str | Path) -> dict[str, str]:
    """``{image_id: object_id}`` from a file of ``<image id> <object id>`` lines (blank lines and
    ``#`` comments ignored; an image listed twice must name the same object)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"object-id list {path} does not exist")
    out: dict[str, str] = {}
    for line_no, line in enumerate(read_text_file(path, "object-id list").splitlines(), 1):
        fields = line.split("#")[0].split()
        if not fields:
            continue
        if len(fields) != 2:
            raise ValueError(
                f"{path}:{line_no}: expected '<image id> <object id>', got {line.strip()!r}"
            )
        image_id, object_id = fields
        if out.setdefault(image_id, object_id) != object_id:
            raise ValueError(f"{path}:{line_no}: {image_id} is listed with two objects")
    return out


def held_out_ids(dataset, data_cfg, kind: str) -> list[str]:
    """Image ids held out by :func:`split_of` (``kind="all"``: every image)."""
    if kind == "all":
        return list(dataset.image_ids)
    return split_of(dataset, data_cfg, kind).test


def write_split(folder: str | Path, split: Split, name: str | None = None) -> tuple[Path, Path]:
    """Write ``<name>-train.txt`` / ``<name>-test.txt`` (name defaults to the split kind)."""
    folder = Path(folder)
    name = name or split.kind
    train = atomic_write_text(folder / f"{name}-train.txt", "".join(f"{i}\n" for i in split.train))
    test = atomic_write_text(folder / f"{name}-test.txt", "".join(f"{i}\n" for i in split.test))
    return train, test


def read_id_list(path: str | Path) -> list[str]:
    """Image ids, one per line (blank lines and ``#`` comments ignored)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"split list {path} does not exist")
    ids = [ln.split("#")[0].strip() for ln in read_text_file(path, "split list").splitlines()]
    ids = [i for i in ids if i]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{path}: an image id is listed twice")
    return ids


def read_split(folder: str | Path, name: str = "image-wise") -> Split:
    """Read ``<name>-train.txt`` and ``<name>-test.txt`` from ``folder``."""
    folder = Path(folder)
    train = read_id_list(folder / f"{name}-train.txt")
    test = read_id_list(folder / f"{name}-test.txt")
    overlap = set(train) & set(test)
    if overlap:
        raise ValueError(f"{folder}/{name}: {len(overlap)} images are in both lists")
    return Split(train, test, name)


def _check_fraction(test_fraction: float, num: int) -> None:
    if not 0.0 < test_fraction < 1.0:
        raise ValueError(f"test fraction must be in (0, 1), got {test_fraction}")
    if num < 2:
        raise ValueError(f"cannot split {num} images")
