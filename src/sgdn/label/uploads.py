"""Label files a person gives the labeller (``POST /v1/label/images/{i}/import``): the authors'
``Label.txt`` becomes the painted base layer, Cornell / Jacquard rectangles two-way grasps and
sgdn ``Rectangles.txt`` one-way grasps; region and box formats (LabelMe, COCO, Pascal VOC) are
refused with what was expected."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

from sgdn.data.labels import read_label_file
from sgdn.label.document import LabelDocument, grasps_from_rectangles, label_text_of
from sgdn.label.errors import LabelError

MAX_IMPORT_BYTES = 20 * 2**20

EXPECTED_IMPORTS = (
    "the authors' <id>Label.txt ('row col width', 'row col theta width' or 'row col theta1 "
    "theta2 width' per line), Cornell <id>cpos.txt (4 'x y' lines per rectangle), Jacquard "
    "<id>_grasps.txt ('x;y;theta;opening;jaws') or sgdn <id>Rectangles.txt ('x y theta "
    "opening jaw')"
)


def import_label_file(name: str, data: bytes, shape: tuple[int, int]) -> dict[str, Any]:
    """A proposal (``{"base"}`` or ``{"items"}``, and a message) from an uploaded label file;
    :class:`LabelError` 422 saying what was expected otherwise (module docstring)."""
    from sgdn.data.cornell import read_cornell_rectangles
    from sgdn.data.jacquard import read_jacquard_grasps
    from sgdn.data.sgdn_format import read_rectangles_file

    head = data.lstrip()[:1]
    if head in (b"{", b"["):
        raise LabelError(
            422, f"{name} is JSON (LabelMe, COCO or another tool's?): region and box tools "
            f"carry no grasp direction, nothing was imported; expected {EXPECTED_IMPORTS}",
        )  # fmt: skip
    if head == b"<":
        raise LabelError(
            422, f"{name} is XML (Pascal VOC?): nothing was imported; expected {EXPECTED_IMPORTS}"
        )
    lower = name.lower()
    with tempfile.TemporaryDirectory(prefix="sgdn-import-") as folder:
        path = Path(folder) / (name if name.isprintable() else "upload.txt")
        path.write_bytes(data)
        try:
            if lower.endswith(("cpos.txt", "cneg.txt")):
                rects, dropped = read_cornell_rectangles(path)
                grasps, kind = grasps_from_rectangles(rects, False), "two-way"
            elif lower.endswith("grasps.txt"):
                grasps, kind = grasps_from_rectangles(read_jacquard_grasps(path), False), "two-way"
            elif lower.endswith("rectangles.txt"):
                grasps, kind = grasps_from_rectangles(read_rectangles_file(path), True), "one-way"
            else:
                label = read_label_file(path, shape)
                return {
                    "base": label_text_of(label),
                    "message": f"imported {label.num_pixels} labelled pixels from {name}",
                }
        except (OSError, ValueError) as error:
            why = str(error).replace(str(path), name)
            raise LabelError(
                422, f"{name} is not a label file sgdn reads ({why}); nothing was imported. "
                f"Expected {EXPECTED_IMPORTS}",
            ) from None  # fmt: skip
    items = LabelDocument(None, list(grasps)).as_dict()["items"]
    return {"items": items, "message": f"imported {len(items)} {kind} grasps from {name}"}
