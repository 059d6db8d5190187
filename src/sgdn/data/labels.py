"""Pixel-level triangle labels: the authors' text format, labels from rectangles, and targets.

Conventions: arrays are ``[row, col]``; rectangles are ``(N, 5)`` ``[x, y, angle, opening, jaw]``
with ``x`` = column and ``y`` = row (see :mod:`sgdn.geometry`); angles are radians,
counter-clockwise on screen; label angles live in ``[0, 2*pi)``; widths are pixels.

The authors' per-pixel text format (one line per labelled pixel, ``row col`` first, may be
floats and are rounded to the nearest pixel):

* ``row col width``: unconstrained angle (round objects, every direction works);
* ``row col theta width``: one direction only;
* ``row col theta1 theta2 width``: two directions (``theta2 = theta1 + pi``).

Several lines for the same pixel union their angles (up to ``S`` = 4 slots, see
:data:`sgdn.encoding.MAX_ANGLES_PER_PIXEL`); the pixel's width is the mean of their widths, and
an unconstrained line makes the pixel unconstrained. Every label (read from text, made from
rectangles or by the geometric labeller) is built by :class:`LabelBuilder` with these rules;
angles within :data:`SAME_ANGLE_TOL` of each other on the circle are one angle.

**Region rule** for parallel-jaw rectangles (:func:`label_from_rectangles`): the paper labels
the thin region where the fingers close, not the whole rectangle. For a rectangle with centre
``c``, closing direction ``u`` (its angle), opening ``o`` and jaw ``j``, the grasp region is the
centred strip ``|<p - c, u>| <= t / 2`` and ``|<p - c, n>| <= jaw_fraction * j / 2`` with
thickness ``t = max(min_thickness_px, opening_fraction * o)`` (defaults: 0.15 of the opening,
at least 3 px; the whole jaw). A pixel belongs to it when its centre does. Symmetric rectangles
give both directions ``theta`` and ``theta + pi``; directional ones only ``theta``. The width is
the opening. **Sparse labels** (``sparse_opening_fraction``): an image with fewer than
``sparse_below`` rectangles (20 by default) is labelled by hand with a few examples of its good
grasps (Cornell: 2-8 rectangles an image), not exhaustively (Jacquard: 38-186), so centres a
little further along the closing direction are likely good too; its strips are then
``sparse_opening_fraction`` of the opening thick instead (None: every image alike).

**Overflow**: a pixel keeps the first ``S`` distinct angles in rectangle order; further angles
are dropped and counted (``return_dropped=True`` returns the count).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from itertools import chain
from pathlib import Path

import numpy as np

from sgdn.data.sample import GraspLabel
from sgdn.encoding import MAX_ANGLES_PER_PIXEL
from sgdn.geometry import circular_difference, direction, normal, wrap_angle
from sgdn.io import read_text_file

SAME_ANGLE_TOL = 1e-3
"""Radians: two label angles closer than this (on the circle) are the same angle."""


@dataclass(frozen=True)
class RegionRule:
    """Which part of a parallel-jaw rectangle becomes triangle-label pixels (module docstring)."""

    opening_fraction: float = 0.15  # the strip where fingers close is thin along the opening
    min_thickness_px: float = 3.0  # so small rectangles still give a connected strip
    jaw_fraction: float = 1.0  # the whole jaw length: every point on the jaw line is a centre
    sparse_opening_fraction: float | None = None  # images labelled with a few examples only
    sparse_below: int = 20  # ... have fewer rectangles than this

    @classmethod
    def from_config(cls, data) -> RegionRule:
        """The rule of a :class:`~sgdn.config.DataConfig` (its ``region_*`` fields)."""
        return cls(
            opening_fraction=data.region_opening_fraction,
            jaw_fraction=data.region_jaw_fraction,
            sparse_opening_fraction=data.region_sparse_opening_fraction,
            sparse_below=data.region_sparse_below,
        )

    def for_count(self, count: int) -> RegionRule:
        """The rule for an image of ``count`` rectangles (sparse labels: module docstring)."""
        if self.sparse_opening_fraction is None or count >= self.sparse_below:
            return self
        return replace(self, opening_fraction=self.sparse_opening_fraction)

    def thickness(self, opening: np.ndarray) -> np.ndarray:
        return np.maximum(self.min_thickness_px, self.opening_fraction * np.asarray(opening))


# --------------------------------------------------------------------------------------------
# Accumulating angles per pixel


class LabelBuilder:
    """Accumulates grasp pixels, angles and widths into a dense :class:`GraspLabel`.

    The one builder of every label (text files, rectangles, the geometric labeller), so one set
    of per-pixel rules (module docstring): a pixel's width is the mean of the widths added to
    it; angles are wrapped into ``[0, 2*pi)`` and an angle within :data:`SAME_ANGLE_TOL` (on the
    circle) of one the pixel holds is the same angle; a pixel keeps its first ``slots`` distinct
    angles and counts the rest in :attr:`num_dropped`. The angles of one :meth:`add` (a two-way
    grasp's ``theta`` and ``theta + pi``) are kept or dropped together.

    Works on a compact table of the touched pixels only (a label has a few thousand grasp
    pixels in an image of hundreds of thousands), scattered into the dense label once in
    :meth:`finish`.
    """

    def __init__(self, shape: tuple[int, int], slots: int = MAX_ANGLES_PER_PIXEL) -> None:
        self.shape = (int(shape[0]), int(shape[1]))
        self.slots = int(slots)
        self.num_dropped = 0
        self._index = np.full(self.shape[0] * self.shape[1], -1, np.int64)  # pixel -> entry
        self._pixels = np.zeros(0, np.int64)  # flat pixel of each entry
        self._angles = np.full((self.slots, 0), np.nan, np.float32)
        self._width_sum = np.zeros(0, np.float64)
        self._width_count = np.zeros(0, np.int32)
        self._any_angle = np.zeros(0, bool)

    def _entries(self, flat: np.ndarray) -> np.ndarray:
        """Entry of every flat pixel (distinct values), appending entries for unseen pixels."""
        entry = self._index[flat]
        new = entry < 0
        if new.any():
            fresh = flat[new]
            start = self._pixels.size
            entry[new] = np.arange(start, start + fresh.size)
            self._index[fresh] = entry[new]
            self._pixels = np.concatenate([self._pixels, fresh])
            pad = np.full((self.slots, fresh.size), np.nan, np.float32)
            self._angles = np.concatenate([self._angles, pad], axis=1)
            self._width_sum = np.concatenate([self._width_sum, np.zeros(fresh.size)])
            self._width_count = np.concatenate([self._width_count, np.zeros(fresh.size, np.int32)])
            self._any_angle = np.concatenate([self._any_angle, np.zeros(fresh.size, bool)])
        return entry

    def add(self, rows: np.ndarray, cols: np.ndarray, angles, width) -> None:
        """Add ``angles`` (a sequence, or None for unconstrained) at the pixels ``rows, cols``."""
        rows = np.asarray(rows, np.int64)
        cols = np.asarray(cols, np.int64)
        if rows.size == 0:
            return
        # one entry per distinct pixel, so the slot search below sees each pixel once
        entry = self._entries(np.unique(rows * self.shape[1] + cols))
        self._width_sum[entry] += np.broadcast_to(np.asarray(width, np.float64), entry.shape)
        self._width_count[entry] += 1
        if angles is None:
            self._any_angle[entry] = True
            return
        self._add_together(entry, [wrap_angle(float(a)) for a in angles])

    def add_records(self, pixels, widths, free, angle_pixels, angle_values) -> None:
        """Add per-line records, in order: line ``i`` labels flat pixel ``pixels[i]`` with width
        ``widths[i]`` (unconstrained where ``free[i]``); angle ``angle_values[j]`` belongs to
        flat pixel ``angle_pixels[j]``. Same rules as :meth:`add`, one call for a whole file."""
        pixels = np.asarray(pixels, np.int64)
        if pixels.size == 0:
            return
        self._entries(np.unique(pixels))
        entry = self._index[pixels]
        np.add.at(self._width_sum, entry, np.asarray(widths, np.float64))
        np.add.at(self._width_count, entry, 1)
        self._any_angle[entry[np.asarray(free, bool)]] = True
        angle_entry = self._index[np.asarray(angle_pixels, np.int64)]
        angles = wrap_angle(np.asarray(angle_values, np.float64).reshape(-1))
        # the k-th angle of every pixel in one step: each step sees each pixel once, in order
        order = np.argsort(angle_entry, kind="stable")
        sorted_entry = angle_entry[order]
        rank = np.arange(order.size) - np.searchsorted(sorted_entry, sorted_entry, side="left")
        for k in range(int(rank.max()) + 1 if rank.size else 0):
            pick = order[rank == k]
            self._add_angles(angle_entry[pick], angles[pick])

    def _add_together(self, entry: np.ndarray, angles: list[float]) -> None:
        """Put every angle of ``angles`` that an entry lacks into its free slots, at the entries
        with room for all of them; elsewhere none (counted as dropped): a full pixel must not
        keep ``theta`` of a two-way grasp without ``theta + pi``, or it would read one-way."""
        slots = self._angles[:, entry]  # [S, P]
        missing = np.stack(
            [~np.any(circular_difference(slots, a) < SAME_ANGLE_TOL, axis=0) for a in angles]
        )  # [A, P]; NaN slots compare False
        fits = missing.sum(axis=0) <= np.isnan(slots).sum(axis=0)
        self.num_dropped += int(np.count_nonzero(missing[:, ~fits]))
        for angle, lacking in zip(angles, missing, strict=True):
            pick = entry[lacking & fits]
            if pick.size:
                self._add_angles(pick, np.full(pick.shape, angle))

    def _add_angles(self, entry: np.ndarray, angles: np.ndarray) -> None:
        """Put ``angles[i]`` (wrapped) into a free slot of the distinct ``entry[i]`` unless the
        entry already holds it."""
        slots = self._angles[:, entry]  # [S, P]
        present = np.any(circular_difference(slots, angles[None]) < SAME_ANGLE_TOL, axis=0)
        empty = np.isnan(slots)  # NaN slots compare False above
        has_room = empty.any(axis=0)
        first_empty = np.argmax(empty, axis=0)
        write = ~present & has_room
        self.num_dropped += int(np.count_nonzero(~present & ~has_room))
        self._angles[first_empty[write], entry[write]] = angles[write]

    def finish(self) -> GraspLabel:
        """The dense label of everything added."""
        label = GraspLabel.empty(self.shape[0], self.shape[1], self.slots)
        pixels = self._pixels
        label.confidence.reshape(-1)[pixels] = 1
        label.any_angle.reshape(-1)[pixels] = self._any_angle
        label.width.reshape(-1)[pixels] = self._width_sum / self._width_count
        label.angles.reshape(self.slots, -1)[:, pixels] = self._angles
        return label


# --------------------------------------------------------------------------------------------
# The authors' text format


def read_label_file(path: str | Path, shape: tuple[int, int]) -> GraspLabel:
    """Read a per-pixel label file (module docstring) into a label of ``shape = (H, W)``.

    Raises ``ValueError`` naming the file and the line for a malformed line or a pixel outside
    the image, ``FileNotFoundError`` for a missing file.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"label file {path} does not exist")
    return label_from_text(read_text_file(path, "label"), shape, path)


def label_from_text(text: str, shape: tuple[int, int], source: str | Path = "label") -> GraspLabel:
    """The label of ``shape = (H, W)`` that the text-format ``text`` describes (module
    docstring); ``ValueError`` naming ``source`` and the line for a malformed line."""
    height, width = int(shape[0]), int(shape[1])
    records = _parse_label_text(text, height, width)
    if records is None:  # something is wrong: the line-by-line reader names the line
        records = _parse_label_lines(Path(source), text, height, width)
    builder = LabelBuilder((height, width))
    builder.add_records(*records)
    return builder.finish()


def _parse_label_text(text: str, height: int, width: int):
    """Vectorised parse of a well-formed label file; None when any line needs a message."""
    fields = [line.split() for line in text.replace(",", " ").splitlines()]
    counts = np.fromiter(map(len, fields), np.int64, len(fields))
    fields = [f for f, n in zip(fields, counts.tolist(), strict=True) if n]
    counts = counts[counts > 0]
    if not fields:
        return [], [], [], [], []
    if not np.isin(counts, (3, 4, 5)).all():
        return None
    try:
        values = np.array(list(map(float, chain.from_iterable(fields))), np.float64)
    except ValueError:
        return None
    if not np.isfinite(values).all() or (np.abs(values) > 2.0**53).any():
        return None  # the line-by-line reader names the line
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    rows = np.rint(values[starts]).astype(np.int64)
    cols = np.rint(values[starts + 1]).astype(np.int64)
    widths = values[starts + counts - 1]
    if ((rows < 0) | (rows >= height) | (cols < 0) | (cols >= width) | (widths < 0)).any():
        return None
    pixels = rows * width + cols
    free = counts == 3
    # angle fields: 3rd field of 4- and 5-field lines, 4th of 5-field lines, in file order
    n_angles = counts - 3
    line_of = np.repeat(np.arange(counts.size), n_angles)
    within = np.arange(line_of.size) - np.repeat(np.cumsum(n_angles) - n_angles, n_angles)
    angle_values = values[starts[line_of] + 2 + within]
    return pixels, widths, free, pixels[line_of], angle_values


def _parse_label_lines(path: Path, text: str, height: int, width: int):
    """Line-by-line parse with an error naming ``path`` and the line (module docstring)."""
    expected = "'row col width', 'row col theta width' or 'row col theta1 theta2 width'"
    pixels, widths, free = [], [], []
    angle_pixels, angle_values = [], []
    for line_no, line in enumerate(text.splitlines(), start=1):
        fields = line.replace(",", " ").split()
        if not fields:
            continue
        if len(fields) not in (3, 4, 5):
            raise ValueError(f"{path}:{line_no}: expected {expected}, got {line.strip()!r}")
        try:
            values = [float(v) for v in fields]
        except ValueError:
            raise ValueError(
                f"{path}:{line_no}: expected numbers ({expected}), got {line.strip()!r}"
            ) from None
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f"{path}:{line_no}: non-finite value in {line.strip()!r}")
        row, col = int(round(values[0])), int(round(values[1]))
        if not (0 <= row < height and 0 <= col < width):
            raise ValueError(
                f"{path}:{line_no}: pixel (row {row}, col {col}) is outside the "
                f"{height}x{width} image"
            )
        if values[-1] < 0:
            raise ValueError(f"{path}:{line_no}: width must be >= 0, got {values[-1]}")
        pixel = row * width + col
        pixels.append(pixel)
        widths.append(values[-1])
        free.append(len(values) == 3)
        for angle in values[2:-1]:
            angle_pixels.append(pixel)
            angle_values.append(angle)
    return pixels, widths, free, angle_pixels, angle_values


def _pair_angles(angles: list[float]) -> list[list[float]]:
    """Group angles into ``[theta, theta + pi]`` pairs where possible, singles otherwise."""
    remaining = sorted(angles)
    groups: list[list[float]] = []
    while remaining:
        first = remaining.pop(0)
        partner = next(
            (a for a in remaining if circular_difference(a, first + math.pi) < SAME_ANGLE_TOL),
            None,
        )
        if partner is None:
            groups.append([first])
        else:
            remaining.remove(partner)
            groups.append([first, partner])
    return groups


def format_label_lines(label: GraspLabel) -> list[str]:
    """The text-format lines of ``label``, in row-major pixel order."""
    lines = []
    rows, cols = np.nonzero(label.confidence)
    for row, col in zip(rows.tolist(), cols.tolist(), strict=True):
        width = f"{float(label.width[row, col]):.4f}"
        if label.any_angle[row, col]:
            lines.append(f"{row} {col} {width}")
        angles = [float(a) for a in label.angles[:, row, col] if np.isfinite(a)]
        for group in _pair_angles(angles):
            lines.append(f"{row} {col} {' '.join(f'{a:.6f}' for a in group)} {width}")
    return lines


def format_label_text(label: GraspLabel) -> str:
    """The whole text-format file of ``label`` (:func:`format_label_lines`, one per line)."""
    lines = format_label_lines(label)
    return "\n".join(lines) + ("\n" if lines else "")


def write_label_file(path: str | Path, label: GraspLabel) -> Path:
    """Write ``label`` in the authors' per-pixel text format (atomically)."""
    from sgdn.io import atomic_write_text

    return atomic_write_text(path, format_label_text(label))


# --------------------------------------------------------------------------------------------
# Labels from parallel-jaw rectangles


def rectangle_region_pixels(
    rect: np.ndarray, shape: tuple[int, int], region: RegionRule = RegionRule()
) -> tuple[np.ndarray, np.ndarray]:
    """``(rows, cols)`` of the pixels in the grasp region of one rectangle (module docstring)."""
    x, y, angle, opening, jaw = (float(v) for v in rect)
    half_t = float(region.thickness(opening)) / 2.0
    half_j = region.jaw_fraction * jaw / 2.0
    reach = math.hypot(half_t, half_j) + 1.0
    height, width = shape
    r0, r1 = max(0, int(math.floor(y - reach))), min(height, int(math.ceil(y + reach)) + 1)
    c0, c1 = max(0, int(math.floor(x - reach))), min(width, int(math.ceil(x + reach)) + 1)
    if r0 >= r1 or c0 >= c1:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    rows, cols = np.mgrid[r0:r1, c0:c1]
    dx, dy = cols - x, rows - y
    (ux, uy), (nx, ny) = direction(angle), normal(angle)
    along = dx * ux + dy * uy  # along the closing direction u
    across = dx * nx + dy * ny  # along the jaw
    inside = (np.abs(along) <= half_t + 1e-9) & (np.abs(across) <= half_j + 1e-9)
    return rows[inside], cols[inside]


def label_from_rectangles(
    rectangles: np.ndarray,
    shape: tuple[int, int],
    directional: bool = False,
    region: RegionRule = RegionRule(),
    return_dropped: bool = False,
):
    """Triangle label of ``shape = (H, W)`` from ``(N, 5)`` rectangles (module docstring).

    ``directional=False`` (parallel-jaw ground truth): every region carries ``theta`` and
    ``theta + pi``. ``directional=True``: only ``theta``. With ``return_dropped`` returns
    ``(label, num_dropped_angles)`` (angles beyond the ``S`` slots of a pixel).
    """
    rects = np.asarray(rectangles, dtype=np.float64).reshape(-1, 5)
    builder = LabelBuilder(shape)
    region = region.for_count(len(rects))
    for rect in rects:
        rows, cols = rectangle_region_pixels(rect, shape, region)
        theta = rect[2]
        angles = [theta] if directional else [theta, theta + math.pi]
        builder.add(rows, cols, angles, rect[3])
    label = builder.finish()
    return (label, builder.num_dropped) if return_dropped else label


# --------------------------------------------------------------------------------------------
# Compact training targets (sgdn.encoding contract) and their decode


def label_to_targets(label: GraspLabel, slots: int = MAX_ANGLES_PER_PIXEL) -> dict[str, np.ndarray]:
    """Compact targets of one image: the contract of :mod:`sgdn.encoding` without the batch axis.

    Returns ``{"confidence": uint8 [H, W], "angles": float16 [S, H, W] (NaN = empty slot,
    radians in [0, 2*pi)), "any_angle": bool [H, W], "width": float16 [H, W] (pixels)}``. The
    label's slots are padded with NaN or must fit into ``slots`` (a used slot beyond raises).
    float16 keeps angles to about 0.004 rad and widths below 256 px to 0.125 px.
    """
    angles = label.angles
    if angles.shape[0] > slots and np.isfinite(angles[slots:]).any():
        raise ValueError(
            f"label uses {angles.shape[0]} angle slots, more than the {slots} of the targets"
        )
    used = min(slots, angles.shape[0])  # the slots beyond stay NaN
    on = label.confidence > 0
    # only the grasp pixels carry values: gather them instead of converting whole maps
    rows, cols = np.nonzero(on)
    out_angles = np.full((slots, *label.shape), np.nan, np.float16)
    out_angles[:used, rows, cols] = angles[:used, rows, cols]
    width = np.zeros(label.shape, np.float16)
    width[rows, cols] = label.width[rows, cols]
    return {
        "confidence": on.astype(np.uint8),
        "angles": out_angles,
        "any_angle": label.any_angle & on,
        "width": width,
    }


def targets_to_label(targets: dict) -> GraspLabel:
    """Decode compact targets (numpy or torch, without batch axis) back into a label."""

    def as_numpy(value):
        return value.cpu().numpy() if hasattr(value, "cpu") else np.asarray(value)

    angles = as_numpy(targets["angles"]).astype(np.float32)
    angles = wrap_angle(angles).astype(np.float32)  # NaN stays NaN
    return GraspLabel(
        confidence=(as_numpy(targets["confidence"]) == 1).astype(np.uint8),
        angles=angles,
        any_angle=as_numpy(targets["any_angle"]).astype(bool),
        width=as_numpy(targets["width"]).astype(np.float32),
    )
