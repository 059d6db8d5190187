"""The images of a labelling session (:func:`find_images`) and their files in the output
folder (:class:`ImageEntry`: ``<id>Label.txt``, ``<id>cpos.txt``, ``<id>Grasps.json`` and the
image; what each holds and which images count: :mod:`sgdn.label.session`)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")
SGDN_IMAGE_SUFFIXES = ("r.png", ".png", ".jpg", ".jpeg")  # what the sgdn: loader finds
MEDIA_TYPES = {
    ".png": "image/png",
    ".jpg": "image/jpeg",
    ".jpeg": "image/jpeg",
    ".bmp": "image/bmp",
}


@dataclass
class ImageEntry:
    """One image of the session and its files in the output folder."""

    index: int
    image_id: str
    path: Path
    out_dir: Path
    shape: tuple[int, int] | None = None  # (H, W) once opened
    keep: dict[Path, str] = field(default_factory=dict)  # files to rename on the first save
    examined: bool = False  # its files in the output folder were looked at (keep is known)

    @property
    def label_path(self) -> Path:
        return self.out_dir / f"{self.image_id}Label.txt"

    @property
    def document_path(self) -> Path:
        return self.out_dir / f"{self.image_id}Grasps.json"

    @property
    def rectangles_path(self) -> Path:
        return self.out_dir / f"{self.image_id}cpos.txt"

    @property
    def out_image(self) -> Path:
        name = self.path.name
        if any(name == self.image_id + s for s in SGDN_IMAGE_SUFFIXES):
            return self.out_dir / name
        return self.out_dir / f"{self.image_id}.png"

    def labelled(self) -> bool:
        """A ``Label.txt`` with at least one grasp pixel (its first line is a label line: a
        cheap look, so that another tool's file of that name does not count)."""
        try:
            with open(self.label_path, "rb") as handle:
                first = handle.readline(4096).decode("utf-8").replace(",", " ").split()
        except (OSError, UnicodeDecodeError):
            return False
        try:
            return len(first) in (3, 4, 5) and all(math.isfinite(float(v)) for v in first)
        except ValueError:
            return False


def find_images(folder: Path, exclude: Path | None = None) -> list[Path]:
    """The session's images under ``folder`` (module docstring), sorted by relative path."""
    found = []
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder)
        if any(part.startswith(".") for part in relative.parts):
            continue
        if exclude is not None and exclude != folder and path.is_relative_to(exclude):
            continue
        name = path.name.lower()
        if path.suffix.lower() in IMAGE_SUFFIXES and not name.endswith("mask.png"):
            if path.is_file():
                found.append(path)
    return found
