"""A labelling session: a folder of images, an output folder, and what was saved for each image.

Images are the ``.png``, ``.jpg``, ``.jpeg`` and ``.bmp`` files under ``images`` (recursively,
sorted; hidden files, ``*mask.png`` companions and the output folder are left out:
:func:`sgdn.label.images.find_images`); each gets
the image id of :func:`sgdn.data.spec.image_id_of_file`, which must be unique. Image
``SUB/NAME`` is saved in ``out/SUB/`` as

* ``<id>Label.txt``: the authors' per-pixel label (:mod:`sgdn.data.labels`), read by ``sgdn:``;
* ``<id>cpos.txt``: the drawn grasps as Cornell parallel-jaw rectangles (4 ``x y`` lines each,
  :func:`sgdn.label.document.document_rectangles`), for parallel-jaw tools;
* ``<id>Grasps.json``: the document as drawn (:mod:`sgdn.label.document`) with the SHA-256 of
  the ``Label.txt`` it made, so that reopening gives back editable grasps;
* the image itself, so that ``sgdn:OUT`` loads the folder: its own file when its name is
  ``<id>`` + ``r.png``, ``.png``, ``.jpg`` or ``.jpeg``, else ``<id>.png``.

Every file is written atomically on every change. Nothing found in ``out`` is lost: a
``Label.txt`` without its ``Grasps.json`` (another tool's) opens as the painted base layer; one
that no longer matches its ``Grasps.json`` wins over it (the stale ``Grasps.json`` is kept as
``<id>Grasps.json.stale-<time>``); one that cannot be read opens an empty document with the
reason, and is kept as ``<id>Label.txt.unreadable-<time>`` when the image is first saved.

A new image starts from what exists, first found first: the saved files, the ``--data``
dataset's labels (region labels as the base layer; Cornell / Jacquard rectangles as two-way
grasps, directional rectangles as one-way grasps), the assistant (``geometric``: the geometric
labeller on the image's mask or depth; a checkpoint: the model's detections), or nothing.
"""

from __future__ import annotations

import base64
import hashlib
import json
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sgdn.data.labels import RegionRule, read_label_file
from sgdn.gripper import PAPER_GRIPPER, GripperPixels
from sgdn.io import atomic_write, atomic_write_json, atomic_write_text, loads_json, read_text_file
from sgdn.label.assist import files_beside, geometric_proposal, model_proposal
from sgdn.label.document import (
    DocumentError,
    LabelDocument,
    cornell_rectangles_text,
    document_rectangles,
    grasps_from_rectangles,
    label_stats,
    label_text_of,
    overlay_png,
    parse_document,
    saved_label,
)
from sgdn.label.errors import LabelError
from sgdn.label.images import IMAGE_SUFFIXES, MEDIA_TYPES, ImageEntry, find_images
from sgdn.label.uploads import MAX_IMPORT_BYTES, import_label_file


@dataclass(frozen=True)
class LabelSettings:
    """``sgdn label``'s flags: where the images are, where labels go, what pre-fills them."""

    images: Path
    out: Path
    data: str | None = None  # dataset spec whose labels pre-fill the images it has
    assist: str | None = None  # "geometric", a checkpoint path, or None
    # the gripper in image pixels; base d: this, else the dataset's, else the model's, else 40
    base_px: float | None = None
    max_opening_px: float = PAPER_GRIPPER.max_opening_px
    finger_radius_px: float = PAPER_GRIPPER.finger_radius_px
    device: str = "cpu"  # where an assisting model runs


class LabelSession:
    """The state of ``sgdn label`` (module docstring); every public method returns JSON-ready
    dicts and raises :class:`LabelError` with a message for the page."""

    def __init__(self, settings: LabelSettings, detector: Any = None) -> None:
        from sgdn.data.spec import image_id_of_file

        self.settings = settings
        self.images_dir = Path(settings.images).resolve()
        self.out = Path(settings.out).resolve()
        if not self.images_dir.is_dir():
            raise FileNotFoundError(f"--images {settings.images} is not a folder")
        if self.out.exists() and not self.out.is_dir():
            raise NotADirectoryError(f"--out {settings.out} is a file, not a folder")
        self.out.mkdir(parents=True, exist_ok=True)
        paths = find_images(self.images_dir, self.out)
        if not paths:
            raise FileNotFoundError(
                f"no images ({', '.join(IMAGE_SUFFIXES)}) under {settings.images}"
            )
        self.entries: list[ImageEntry] = []
        seen: dict[str, Path] = {}
        for path in paths:
            image_id = image_id_of_file(path)
            if image_id in seen:
                raise ValueError(
                    f"{seen[image_id]} and {path} have the same image id {image_id!r}: the "
                    "sgdn: loader would mix their labels; rename one"
                )
            seen[image_id] = path
            out_dir = self.out / path.parent.relative_to(self.images_dir)
            self.entries.append(ImageEntry(len(self.entries), image_id, path, out_dir))
        self.dataset = None
        self._dataset_index: dict[str, int] = {}
        if settings.data:
            from sgdn.data.spec import open_dataset

            self.dataset = open_dataset(settings.data)
            self._dataset_index = {i: k for k, i in enumerate(self.dataset.image_ids)}
        self.detector = detector
        base = settings.base_px
        if base is None and self.dataset is not None:
            base = self.dataset.gripper_base_px
        if base is None and detector is not None:
            base = detector.base_px
        self.gripper = GripperPixels(
            base_px=float(base if base is not None else PAPER_GRIPPER.base_px),
            max_opening_px=settings.max_opening_px,
            finger_radius_px=settings.finger_radius_px,
        )
        self.region = RegionRule()
        self._lock = threading.Lock()

    # -- what the page asks -------------------------------------------------------------------

    def summary(self) -> dict[str, Any]:
        """The images (id, name, labelled), progress, gripper and assistant."""
        images = [
            {"index": e.index, "id": e.image_id, "name": str(e.path.relative_to(self.images_dir)),
             "labelled": e.labelled(), "in_data": e.image_id in self._dataset_index}
            for e in self.entries
        ]  # fmt: skip
        return {
            "images": images,
            "labelled": sum(i["labelled"] for i in images),
            "total": len(images),
            "out": str(self.out),
            "data": self.settings.data,
            "assist": self.assist_kind(),
            "gripper": {
                "base_px": self.gripper.base_px,
                "max_opening_px": self.gripper.max_opening_px,
            },
            "region": {
                "opening_fraction": self.region.opening_fraction,
                "min_thickness_px": self.region.min_thickness_px,
            },
        }

    def assist_kind(self) -> str | None:
        if self.settings.assist is None:
            return None
        return "geometric" if self.settings.assist == "geometric" else "model"

    def entry(self, index: int) -> ImageEntry:
        if not 0 <= index < len(self.entries):
            raise LabelError(404, f"no image {index}: the session has {len(self.entries)}")
        return self.entries[index]

    def image_file(self, index: int) -> tuple[Path, str]:
        """The image's file and media type (checked: an image, not too large)."""
        entry = self.entry(index)
        self._shape(entry)
        return entry.path, MEDIA_TYPES[entry.path.suffix.lower()]

    def open(self, index: int) -> dict[str, Any]:
        """The image's document, where it came from, messages, and its label's overlay."""
        entry = self.entry(index)
        shape = self._shape(entry)
        messages: list[str] = []
        document, origin = self._saved_document(entry, shape, messages)
        if document is None:
            document, origin = self._initial_document(entry, shape, messages)
        return {
            "index": index, "id": entry.image_id,
            "name": str(entry.path.relative_to(self.images_dir)),
            "image_size": {"height": shape[0], "width": shape[1]},
            "document": document.as_dict(), "origin": origin, "messages": messages,
            "saved": origin == "saved", **self._rendering(document, shape),
        }  # fmt: skip

    def save(self, index: int, data: Any) -> dict[str, Any]:
        """Check the document, then write its files atomically (module docstring)."""
        entry = self.entry(index)
        shape = self._shape(entry)
        try:
            document = parse_document(data, shape)
        except DocumentError as error:
            raise LabelError(422, f"not saved: {error}") from None
        text, label = saved_label(document, shape, self.region)
        if not entry.examined:  # saved before it was opened: keep what it would have kept
            self._saved_document(entry, shape, [])
        messages = []
        with self._lock:
            for path, why in list(entry.keep.items()):
                if path.exists():
                    kept = path.with_name(f"{path.name}.{why}-{time.strftime('%Y%m%d-%H%M%S')}")
                    path.replace(kept)
                    messages.append(f"kept the earlier {path.name} as {kept.name}")
                del entry.keep[path]
            self._write_image(entry)
            atomic_write_text(entry.label_path, text)
            atomic_write_text(
                entry.rectangles_path, cornell_rectangles_text(document_rectangles(document))
            )
            atomic_write_json(
                entry.document_path,
                {**document.as_dict(), "image": entry.out_image.name,
                 "image_size": list(shape), "gripper_base_px": self.gripper.base_px,
                 "label_sha256": hashlib.sha256(text.encode()).hexdigest()},
            )  # fmt: skip
        return {
            "saved": True, "messages": messages,
            "files": [str(p.relative_to(self.out)) for p in
                      (entry.label_path, entry.rectangles_path, entry.document_path)],
            "labelled": sum(e.labelled() for e in self.entries),
            **self._rendering(document, shape, label),
        }  # fmt: skip

    def assist(self, index: int) -> dict[str, Any]:
        """A proposal from the assistant: ``{"base": text}`` (geometric) or ``{"items": [...]}``
        (model), and a message; the page adds it as an undoable change."""
        entry = self.entry(index)
        shape = self._shape(entry)
        kind = self.assist_kind()
        if kind is None:
            raise LabelError(
                409, "no assistant: start sgdn label with --assist geometric or --assist CKPT"
            )
        if kind == "geometric":
            return self._geometric(entry, shape)
        return self._model(entry)

    def import_file(self, index: int, name: str, data: bytes) -> dict[str, Any]:
        """A proposal from a label file the person gave: the authors' ``…Label.txt`` (base
        layer), Cornell ``cpos.txt`` / Jacquard ``grasps.txt`` (two-way grasps) or sgdn
        ``Rectangles.txt`` (one-way grasps); anything else is refused with what was expected."""
        entry = self.entry(index)
        shape = self._shape(entry)
        name = Path(name or "uploaded file").name
        if len(data) > MAX_IMPORT_BYTES:
            raise LabelError(413, f"{name} is over {MAX_IMPORT_BYTES >> 20} MB: not a label file")
        return import_label_file(name, data, shape)

    # -- helpers ------------------------------------------------------------------------------

    def _shape(self, entry: ImageEntry) -> tuple[int, int]:
        """``(H, W)`` as OpenCV decodes the image (the ``sgdn:`` loader's), size checked first."""
        if entry.shape is not None:
            return entry.shape
        import cv2

        from sgdn.detect.inputs import ImageTooLarge, check_image_pixels, image_header_size

        name = entry.path.relative_to(self.images_dir)
        try:
            check_image_pixels(*image_header_size(entry.path), str(name))
        except ImageTooLarge as error:
            raise LabelError(413, f"cannot label {name}: {error}") from None
        except (OSError, ValueError) as error:
            raise LabelError(422, f"cannot label {name}: {error}") from None
        bgr = cv2.imread(str(entry.path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise LabelError(422, f"cannot label {name}: OpenCV cannot decode it (corrupt?)")
        entry.shape = (int(bgr.shape[0]), int(bgr.shape[1]))
        return entry.shape

    def _saved_document(self, entry: ImageEntry, shape, messages: list[str]):
        """The saved document (module docstring), or ``(None, None)``."""
        entry.examined = True
        label_text = None
        if entry.label_path.exists():
            try:
                label_text = read_text_file(entry.label_path, "label")
            except (OSError, ValueError) as error:
                return self._unreadable(entry, str(error), messages)
        if entry.document_path.exists():
            try:
                stored = loads_json(read_text_file(entry.document_path, "JSON"))
                if not isinstance(stored, dict):  # another tool's file, or a damaged one
                    raise ValueError(f"its JSON is {json.dumps(stored)[:40]}, not an object")
                digest = stored.pop("label_sha256", None)
                for key in ("image", "image_size", "gripper_base_px"):
                    stored.pop(key, None)
                document = parse_document(stored, shape)
            except (OSError, ValueError) as error:  # DocumentError and JSON errors included
                messages.append(
                    f"{entry.document_path.name} cannot be read ({error}); it is kept as a "
                    "copy when this image is saved"
                )
                entry.keep[entry.document_path] = "unreadable"
                document = digest = None
            if document is not None:
                if label_text is None:
                    messages.append(
                        f"{entry.label_path.name} was missing: made again from "
                        f"{entry.document_path.name} when this image is saved"
                    )
                    return document, "saved"
                if digest == hashlib.sha256(label_text.encode()).hexdigest():
                    return document, "saved"
                messages.append(
                    f"{entry.label_path.name} was changed after sgdn label saved it: its pixels "
                    f"are loaded; the grasps as drawn before are kept in a copy of "
                    f"{entry.document_path.name} when this image is saved"
                )
                entry.keep[entry.document_path] = "stale"
        if label_text is None:
            return None, None
        try:
            label = read_label_file(entry.label_path, shape)
        except ValueError as error:
            return self._unreadable(entry, str(error), messages)
        messages.append(
            f"loaded {entry.label_path.name} ({label.num_pixels} pixels) as a painted layer: "
            "paint or erase over it"
        )
        return LabelDocument(label_text_of(label), []), "label-file"

    def _unreadable(self, entry: ImageEntry, why: str, messages: list[str]):
        messages.append(
            f"{entry.label_path.name} in the output folder is not a label sgdn can read "
            f"({why.replace(str(entry.label_path), entry.label_path.name)}); this image starts "
            "empty and that file is kept, renamed, when you save here"
        )
        entry.keep[entry.label_path] = "unreadable"
        entry.keep.setdefault(entry.document_path, "stale")
        return LabelDocument(), "empty"

    def _initial_document(self, entry: ImageEntry, shape, messages: list[str]):
        if entry.image_id in self._dataset_index:
            try:
                sample = self.dataset[self._dataset_index[entry.image_id]]
            except (OSError, ValueError) as error:
                messages.append(f"{self.settings.data}: cannot read {entry.image_id} ({error})")
            else:
                if tuple(sample.image.shape[:2]) != tuple(shape):
                    messages.append(
                        f"{self.settings.data}'s {entry.image_id} is {sample.image.shape[1]} x "
                        f"{sample.image.shape[0]}, not {shape[1]} x {shape[0]}: its labels "
                        "are not used"
                    )
                elif sample.label is not None and sample.label.num_pixels:
                    messages.append(f"started from the region labels of {self.settings.data}")
                    return LabelDocument(label_text_of(sample.label), []), "data"
                elif len(sample.rectangles):
                    grasps = grasps_from_rectangles(sample.rectangles, sample.directional)
                    kind = "one-way" if sample.directional else "two-way"
                    messages.append(
                        f"started from {len(grasps)} rectangles of {self.settings.data} "
                        f"({kind} grasps)"
                    )
                    return LabelDocument(None, list(grasps)), "data"
        if self.assist_kind() is not None:
            try:
                proposal = self.assist(entry.index)
            except LabelError as error:
                messages.append(error.message)
            else:
                messages.append(proposal["message"])
                items = parse_document({"items": proposal.get("items", [])}).items
                return LabelDocument(proposal.get("base"), items), "assist"
        return LabelDocument(), "empty"

    def _rendering(self, document: LabelDocument, shape, label=None) -> dict[str, Any]:
        if label is None:
            label = saved_label(document, shape, self.region)[1]
        overlay = base64.b64encode(overlay_png(label)).decode("ascii")
        return {"stats": label_stats(label), "overlay": f"data:image/png;base64,{overlay}"}

    def _write_image(self, entry: ImageEntry) -> None:
        """The image in the output folder, once (so that ``sgdn:OUT`` loads the folder)."""
        target = entry.out_image
        if target.resolve() == entry.path.resolve() or target.exists():
            return
        if target.suffix.lower() == entry.path.suffix.lower():
            atomic_write(target, lambda f: f.write(entry.path.read_bytes()))
            return
        import cv2

        bgr = cv2.imread(str(entry.path), cv2.IMREAD_COLOR)
        ok, data = cv2.imencode(".png", bgr)
        if not ok:
            raise LabelError(500, f"cannot write {target.name}")
        atomic_write(target, lambda f: f.write(data.tobytes()))

    def _geometric(self, entry: ImageEntry, shape) -> dict[str, Any]:
        mask, depth, source = self._mask_and_depth(entry, shape)
        return geometric_proposal(entry.image_id, mask, depth, source, self.gripper)

    def _mask_and_depth(self, entry: ImageEntry, shape):
        """The image's mask and depth: from ``--data``, else files beside the image."""
        if entry.image_id in self._dataset_index:
            try:
                sample = self.dataset[self._dataset_index[entry.image_id]]
            except (OSError, ValueError):
                sample = None
            if sample is not None and (sample.mask is not None or sample.depth is not None):
                return sample.mask, sample.depth, self.settings.data
        return files_beside(entry.path, entry.image_id, shape)

    def _model(self, entry: ImageEntry) -> dict[str, Any]:
        return model_proposal(self.detector, entry.path, self.gripper.base_px)
