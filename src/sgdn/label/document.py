"""One image's hand labels as drawn (a *document*), and the per-pixel label they make.

Conventions: points are ``(x, y)`` with ``x`` = column, ``y`` = row, in the image's pixels
(pixel centres at integer coordinates); angles are radians, counter-clockwise on screen, the
unit vector of ``theta`` is ``(cos theta, -sin theta)`` and points to the single finger;
widths are pixels.

A document is a painted **base** layer (text in the authors' per-pixel format, or None: a
label file written by another tool, ``--data`` region labels, the geometric labeller) and a
list of **items** in the order they were drawn (JSON, as the web app sends it):

* ``{"kind": "grasp", "x", "y", "theta", "width", "mode", "jaw"}``: a triangle grasp (centre,
  direction to the single finger, opening ω, ``jaw`` = how far the centre may slide along the
  two-finger side, the gripper's base d unless imported from a rectangle). It labels the
  region :func:`sgdn.data.labels.rectangle_region_pixels` gives the rectangle ``(x, y, theta,
  width, jaw)``, as ``sgdn relabel`` labels parallel-jaw rectangles: a strip across the
  grasp's height, 15 % of ω (at least 3 px) thick, ``jaw`` long;
* ``{"kind": "paint", "points": [[x, y], ...], "radius", "mode", "theta", "width"}``: a brush
  stroke: every pixel whose centre lies within ``radius`` of the polyline gets the brush's
  direction mode, direction and width, replacing what was there;
* ``{"kind": "erase", "points": [[x, y], ...], "radius"}``: clears those pixels.

``mode`` is ``"one"`` (only ``theta``), ``"two"`` (``theta`` and ``theta + pi``) or ``"any"``
(every direction): the three line kinds of the authors' format. Grasps add to what the pixel
holds (angles union, widths averaged: :class:`sgdn.data.labels.LabelBuilder`'s rules); strokes
replace it; later items win over earlier ones and over the base.

What is saved is the text of the label (:func:`saved_label`), and the label the app shows is
read back from that text, so the file and ``sgdn:`` loading agree bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from sgdn.data.labels import LabelBuilder, RegionRule, format_label_text, label_from_text
from sgdn.data.sample import GraspLabel
from sgdn.geometry import GraspRectangle, normalize_symmetric_angle, wrap_angle

DOCUMENT_FORMAT = "sgdn-label-document/1"
MODES = ("one", "two", "any")
MAX_ITEMS = 20_000
MAX_STROKE_POINTS = 20_000
MAX_RADIUS_PX = 500.0
MAX_WIDTH_PX = 100_000.0
ANY_DIRECTION_RECTANGLES = 4
"""An any-direction grasp becomes this many parallel-jaw rectangles, 180° / 4 apart."""
DEFAULT_REGION = RegionRule()
"""The region a drawn grasp labels: ``sgdn relabel``'s rule for rectangles."""


class DocumentError(ValueError):
    """A document that cannot be used: the message names the item and field."""


def mode_angles(mode: str, theta: float) -> list[float] | None:
    """The label angles of a direction mode (None: any direction)."""
    if mode == "one":
        return [wrap_angle(theta)]
    if mode == "two":
        return [wrap_angle(theta), wrap_angle(theta + math.pi)]
    return None


@dataclass(frozen=True)
class DrawnGrasp:
    """A triangle grasp drawn by hand (module docstring); ``theta`` towards the single finger."""

    x: float
    y: float
    theta: float
    width: float
    mode: str = "one"
    jaw: float = 40.0
    kind: str = field(default="grasp", init=False)

    def rectangle(self) -> np.ndarray:
        """``[x, y, theta, width, jaw]``: the rectangle whose grasp region it labels."""
        return np.array([self.x, self.y, self.theta, self.width, self.jaw], np.float64)

    def pixels(self, shape: tuple[int, int], region: RegionRule) -> np.ndarray:
        from sgdn.data.labels import rectangle_region_pixels

        rows, cols = rectangle_region_pixels(self.rectangle(), shape, region)
        return rows * shape[1] + cols


@dataclass(frozen=True)
class Stroke:
    """A brush (``kind="paint"``) or eraser (``kind="erase"``) stroke: ``points`` ``(N, 2)`` of
    ``(x, y)`` and a radius in pixels; paint strokes carry a mode, direction and width."""

    kind: str
    points: tuple[tuple[float, float], ...]
    radius: float
    mode: str = "one"
    theta: float = 0.0
    width: float = 0.0

    def pixels(self, shape: tuple[int, int], region: RegionRule | None = None) -> np.ndarray:
        """Flat indices of the pixels whose centre lies within :attr:`radius` of the polyline."""
        return capsule_pixels(np.asarray(self.points, np.float64), self.radius, shape)


def capsule_pixels(points: np.ndarray, radius: float, shape: tuple[int, int]) -> np.ndarray:
    """Sorted flat indices (``row * W + col``) of the pixels whose centre is within ``radius``
    of the polyline through ``points`` ``(N, 2)`` of ``(x, y)`` (one point: a disc)."""
    height, width = int(shape[0]), int(shape[1])
    hit = np.zeros((height, width), bool)
    points = np.asarray(points, np.float64).reshape(-1, 2)
    starts = points if len(points) == 1 else points[:-1]
    ends = points if len(points) == 1 else points[1:]
    for (x0, y0), (x1, y1) in zip(starts, ends, strict=True):
        c0 = max(0, math.floor(min(x0, x1) - radius))
        c1 = min(width, math.ceil(max(x0, x1) + radius) + 1)
        r0 = max(0, math.floor(min(y0, y1) - radius))
        r1 = min(height, math.ceil(max(y0, y1) + radius) + 1)
        if c0 >= c1 or r0 >= r1:
            continue
        rows, cols = np.mgrid[r0:r1, c0:c1]
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy
        if length2 > 0:
            t = np.clip(((cols - x0) * dx + (rows - y0) * dy) / length2, 0.0, 1.0)
        else:
            t = np.zeros(rows.shape)
        distance2 = (cols - (x0 + t * dx)) ** 2 + (rows - (y0 + t * dy)) ** 2
        hit[r0:r1, c0:c1] |= distance2 <= radius * radius + 1e-9
    return np.flatnonzero(hit)


@dataclass
class LabelDocument:
    """A base layer (authors' text format, or None) and the items drawn on top, in order."""

    base: str | None = None
    items: list[DrawnGrasp | Stroke] = field(default_factory=list)

    def grasps(self) -> list[DrawnGrasp]:
        return [item for item in self.items if isinstance(item, DrawnGrasp)]

    def as_dict(self) -> dict[str, Any]:
        """The JSON form :func:`parse_document` reads (the web app's and the sidecar's)."""
        items = []
        for item in self.items:
            record = asdict(item)
            if isinstance(item, Stroke):
                record["points"] = [list(p) for p in item.points]
                if item.kind == "erase":
                    record = {k: record[k] for k in ("kind", "points", "radius")}
            items.append(record)
        return {"format": DOCUMENT_FORMAT, "base": self.base, "items": items}


# --- reading a document (JSON from the page or the sidecar file) ----------------------------


def parse_document(data: Any, shape: tuple[int, int] | None = None) -> LabelDocument:
    """A :class:`LabelDocument` from its JSON form, every field checked; ``shape = (H, W)``
    also checks the base layer's pixels. Raises :class:`DocumentError` naming the field."""
    if not isinstance(data, dict):
        raise DocumentError('a label document is a JSON object {"base": ..., "items": [...]}')
    fmt = data.get("format", DOCUMENT_FORMAT)
    if fmt != DOCUMENT_FORMAT:
        raise DocumentError(f"unknown document format {fmt!r}; expected {DOCUMENT_FORMAT!r}")
    unknown = sorted(set(data) - {"format", "base", "items"})
    if unknown:
        raise DocumentError(f"unknown document field(s) {unknown}; expected base, items")
    base = data.get("base")
    if base is not None and not isinstance(base, str):
        raise DocumentError("'base' must be text in the authors' label format, or null")
    if base is not None and shape is not None:
        try:
            label_from_text(base, shape, "the base layer")
        except ValueError as error:
            raise DocumentError(str(error)) from None
    items = data.get("items", [])
    if not isinstance(items, list):
        raise DocumentError("'items' must be a list")
    if len(items) > MAX_ITEMS:
        raise DocumentError(f"{len(items)} items, more than the {MAX_ITEMS} a document may hold")
    return LabelDocument(
        base or None, [_item(record, f"items[{i}]") for i, record in enumerate(items)]
    )


def _item(record: Any, where: str) -> DrawnGrasp | Stroke:
    if not isinstance(record, dict):
        raise DocumentError(f"{where} must be an object with a 'kind'")
    kind = record.get("kind")
    fields = {
        "grasp": {"kind", "x", "y", "theta", "width", "mode", "jaw"},
        "paint": {"kind", "points", "radius", "mode", "theta", "width"},
        "erase": {"kind", "points", "radius"},
    }
    if not isinstance(kind, str) or kind not in fields:  # a list or an object is unhashable
        raise DocumentError(f"{where}.kind must be 'grasp', 'paint' or 'erase', got {kind!r}")
    missing = sorted(fields[kind] - set(record))
    unknown = sorted(set(record) - fields[kind])
    if missing or unknown:
        problems = [
            f"{what} {names}"
            for what, names in (("missing", missing), ("unknown", unknown))
            if names
        ]
        raise DocumentError(
            f"{where} ({kind}): {', '.join(problems)}; a {kind} has {sorted(fields[kind])}"
        )
    if kind == "grasp":
        return DrawnGrasp(
            x=_number(record, "x", where),
            y=_number(record, "y", where),
            theta=wrap_angle(_number(record, "theta", where)),
            width=_number(record, "width", where, 0.0, MAX_WIDTH_PX),
            mode=_mode(record, where),
            jaw=_number(record, "jaw", where, 0.0, MAX_WIDTH_PX, above=True),
        )
    points = record["points"]
    if not isinstance(points, list) or not 1 <= len(points) <= MAX_STROKE_POINTS:
        raise DocumentError(f"{where}.points must be a list of 1 to {MAX_STROKE_POINTS} [x, y]")
    checked = []
    for k, point in enumerate(points):
        if not (isinstance(point, list) and len(point) == 2):
            raise DocumentError(f"{where}.points[{k}] must be [x, y]")
        checked.append(
            (_number({"x": point[0]}, "x", f"{where}.points[{k}]"),
             _number({"y": point[1]}, "y", f"{where}.points[{k}]"))
        )  # fmt: skip
    radius = _number(record, "radius", where, 0.0, MAX_RADIUS_PX, above=True)
    if kind == "erase":
        return Stroke("erase", tuple(checked), radius)
    return Stroke(
        "paint", tuple(checked), radius, _mode(record, where),
        wrap_angle(_number(record, "theta", where)),
        _number(record, "width", where, 0.0, MAX_WIDTH_PX),
    )  # fmt: skip


def _number(record: dict, key: str, where: str, low=None, high=None, above=False) -> float:
    value = record[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DocumentError(f"{where}.{key} must be a finite number, got {value!r}")
    value = float(value)
    if low is not None and (value < low or (above and value == low) or value > high):
        bounds = f"({low:g}, {high:g}]" if above else f"[{low:g}, {high:g}]"
        raise DocumentError(f"{where}.{key} must be in {bounds} pixels, got {value:g}")
    return value


def _mode(record: dict, where: str) -> str:
    mode = record["mode"]
    if mode not in MODES:
        raise DocumentError(f"{where}.mode must be one of {list(MODES)}, got {mode!r}")
    return mode


# --- the per-pixel label ---------------------------------------------------------------------


def rasterise(
    document: LabelDocument, shape: tuple[int, int], region: RegionRule = DEFAULT_REGION
) -> GraspLabel:
    """The per-pixel label of ``document`` at ``shape = (H, W)`` (module docstring's rules)."""
    height, width = int(shape[0]), int(shape[1])
    cut = np.full(height * width, -1, np.int64)  # the last stroke over each pixel
    contributions = []
    for index, item in enumerate(document.items):
        flat = item.pixels((height, width), region)
        if isinstance(item, Stroke):
            cut[flat] = index
            if item.kind == "erase":
                continue
        angles = mode_angles(item.mode, item.theta)
        contributions.append((index, flat, angles, item.width))
    builder = LabelBuilder((height, width))
    if document.base:
        _add_base(builder, label_from_text(document.base, (height, width), "the base layer"), cut)
    for index, flat, angles, item_width in contributions:
        kept = flat[cut[flat] <= index]
        builder.add(kept // width, kept % width, angles, item_width)
    return builder.finish()


def _add_base(builder: LabelBuilder, base: GraspLabel, cut: np.ndarray) -> None:
    """The base label's pixels that no stroke covered, one record per pixel."""
    flat = np.flatnonzero(base.confidence.reshape(-1))
    flat = flat[cut[flat] < 0]
    slots = base.angles.reshape(base.angles.shape[0], -1)[:, flat]  # [S, P]
    slot_index, pixel_index = np.nonzero(np.isfinite(slots))
    order = np.lexsort((slot_index, pixel_index))  # each pixel's angles in slot order
    builder.add_records(
        flat,
        base.width.reshape(-1)[flat],
        base.any_angle.reshape(-1)[flat],
        flat[pixel_index[order]],
        slots[slot_index[order], pixel_index[order]],
    )


def saved_label(
    document: LabelDocument, shape: tuple[int, int], region: RegionRule = DEFAULT_REGION
) -> tuple[str, GraspLabel]:
    """``(text, label)``: the authors'-format text of the document's label, and the label read
    back from that text (what ``sgdn:`` loading gives, bit for bit)."""
    text = format_label_text(rasterise(document, shape, region))
    return text, label_from_text(text, shape, "the saved label")


def label_stats(label: GraspLabel) -> dict[str, int]:
    """Labelled pixels, by direction mode (a pixel with 3 or more angles counts as ``two``)."""
    on = label.confidence > 0
    count = np.isfinite(label.angles).sum(axis=0)
    anywhere = on & label.any_angle
    return {
        "pixels": int(on.sum()),
        "one": int((on & ~label.any_angle & (count == 1)).sum()),
        "two": int((on & ~label.any_angle & (count >= 2)).sum()),
        "any": int(anywhere.sum()),
    }


MODE_COLOURS = {"one": (255, 140, 0), "two": (0, 200, 255), "any": (170, 255, 0)}
"""RGB of each direction mode in the overlay (the web app's legend uses the same)."""


def overlay_png(label: GraspLabel, alpha: int = 150) -> bytes:
    """An RGBA PNG of the label at the image's size: each labelled pixel in its mode's colour."""
    import cv2

    on = label.confidence > 0
    count = np.isfinite(label.angles).sum(axis=0)
    rgba = np.zeros((*label.shape, 4), np.uint8)
    for mode, where in (
        ("one", on & (count == 1)),
        ("two", on & (count >= 2)),
        ("any", on & label.any_angle),
    ):
        rgba[where, :3] = MODE_COLOURS[mode]
        rgba[where, 3] = alpha
    ok, data = cv2.imencode(".png", rgba[..., [2, 1, 0, 3]])  # OpenCV writes BGRA
    if not ok:
        raise ValueError("cannot encode the label overlay")
    return data.tobytes()


# --- parallel-jaw rectangles and imports -----------------------------------------------------


def document_rectangles(document: LabelDocument) -> np.ndarray:
    """``(N, 5)`` parallel-jaw rectangles ``[x, y, angle, opening, jaw]`` of the drawn grasps
    (angle modulo pi, in ``[-pi/2, pi/2)``): one per one- or two-way grasp, and
    :data:`ANY_DIRECTION_RECTANGLES` per any-direction grasp. Painted regions have none."""
    out = []
    for grasp in document.grasps():
        turns = ANY_DIRECTION_RECTANGLES if grasp.mode == "any" else 1
        for k in range(turns):
            angle = normalize_symmetric_angle(grasp.theta + k * math.pi / turns)
            out.append([grasp.x, grasp.y, angle, grasp.width, grasp.jaw])
    return np.array(out, np.float64).reshape(-1, 5)


def cornell_rectangles_text(rectangles: np.ndarray) -> str:
    """Cornell's ``cpos.txt``: 4 ``x y`` lines per rectangle, vertex 0 -> 1 along the opening."""
    lines = []
    for rect in np.asarray(rectangles, np.float64).reshape(-1, 5):
        for x, y in GraspRectangle(*rect).to_cornell_corners():
            lines.append(f"{x:.3f} {y:.3f}")
    return "\n".join(lines) + ("\n" if lines else "")


def grasps_from_rectangles(rectangles: np.ndarray, directional: bool) -> list[DrawnGrasp]:
    """Editable grasps of ``(N, 5)`` rectangles: two-way for parallel-jaw (symmetric) ones, one-way
    for directional ones, each keeping its centre, angle, opening and jaw, so that their label
    is :func:`sgdn.data.labels.label_from_rectangles`'s (``sgdn relabel``'s)."""
    mode = "one" if directional else "two"
    return [
        DrawnGrasp(float(x), float(y), wrap_angle(float(a)), float(o), mode, float(j))
        for x, y, a, o, j in np.asarray(rectangles, np.float64).reshape(-1, 5)
        if o >= 0 and j > 0
    ]


def grasps_from_detection(detection, jaw: float, same_tolerance: float = math.radians(20)):
    """Editable one-way grasps of a :class:`~sgdn.detect.detector.Detection` (two-way where the
    point's likely directions hold the opposite one too, within ``same_tolerance``)."""
    from sgdn.geometry import circular_difference

    out = []
    for grasp, angles in zip(detection.grasps, detection.angles, strict=True):
        opposite = any(
            circular_difference(a, grasp.theta + math.pi) < same_tolerance for a in angles
        )
        mode = "two" if opposite else "one"
        out.append(DrawnGrasp(grasp.x, grasp.y, grasp.theta, grasp.width, mode, float(jaw)))
    return out


def label_text_of(label: GraspLabel) -> str | None:
    """The base-layer text of a label (None when it has no grasp pixel)."""
    return format_label_text(label) if label.num_pixels else None
