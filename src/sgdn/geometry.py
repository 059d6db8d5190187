"""Grasp geometry: oriented base-fixed triangles, grasp rectangles, and their conversions.

Conventions (every function below follows them):

* Pixel coordinates: ``x`` = column (right), ``y`` = row (down). A point is ``(x, y)``.
* Angles are radians, counter-clockwise **on screen** from the +x axis. Because ``y`` points
  down, the unit vector of angle ``a`` in pixel coordinates is ``(cos a, -sin a)``
  (:func:`direction`), and its +90 degree turn on screen is ``(-sin a, -cos a)``
  (:func:`normal`). Directions wrap into ``[0, 2*pi)`` (:func:`wrap_angle`), parallel-jaw angles
  into ``[-pi/2, pi/2)`` (:func:`normalize_symmetric_angle`); :func:`circular_difference`
  compares angles on the circle. This module is the one home of these conventions: the rest of
  the package calls these functions instead of writing them out.
* A :class:`TriangleGrasp` (three-finger gripper) is directional: ``theta`` in ``[0, 2*pi)``
  points from the centre of the triangle's height towards the apex (the single-finger side);
  the base, of length ``base`` (``d`` in the paper, 40 px), is the two-finger side. ``theta`` and
  ``theta + pi`` are different grasps.
* A :class:`GraspRectangle` (parallel-jaw gripper) has a centre, an ``angle`` (the direction in
  which the jaws close, i.e. along the opening), an ``opening`` (gripper stroke, along ``angle``)
  and a ``jaw`` size (perpendicular to ``angle``). For parallel-jaw ground truth the angle is
  only meaningful modulo ``pi``; rectangles made from triangles keep the triangle's direction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

TWO_PI = 2.0 * math.pi
DEFAULT_BASE_PX = 40.0
"""The triangle's fixed base ``d`` in pixels (paper, section III-A)."""

AngleMode = Literal["symmetric", "directional"]


def wrap_angle(theta):
    """Angles in radians wrapped into ``[0, 2*pi)`` (float or array; NaN stays NaN)."""
    wrapped = np.mod(np.asarray(theta, dtype=np.float64), TWO_PI)
    # the mod of a tiny negative number can round up to exactly 2*pi
    wrapped = np.where(wrapped >= TWO_PI, 0.0, wrapped)
    return float(wrapped) if np.ndim(wrapped) == 0 else wrapped


def normalize_angle(theta: float) -> float:
    """Wrap one angle in radians into ``[0, 2*pi)`` (:func:`wrap_angle` of a float)."""
    return float(wrap_angle(float(theta)))


def normalize_symmetric_angle(angle: float) -> float:
    """Wrap an angle in radians into ``[-pi/2, pi/2)``, the range of parallel-jaw rectangles."""
    wrapped = math.fmod(angle + math.pi / 2.0, math.pi)
    if wrapped < 0.0:
        wrapped += math.pi
    if wrapped >= math.pi:
        wrapped = 0.0
    return wrapped - math.pi / 2.0


def circular_difference(a, b, period: float = TWO_PI):
    """``|a - b|`` on a circle of ``period`` (radians, broadcasting): in ``[0, period / 2]``.

    ``period=2*pi`` compares directions (three-finger grasps), ``period=pi`` parallel-jaw angles.
    """
    half = period / 2.0
    a = np.asarray(a, dtype=np.float64)
    diff = np.abs(np.mod(a - np.asarray(b, dtype=np.float64) + half, period) - half)
    return float(diff) if np.ndim(diff) == 0 else diff


def angle_difference(a: float | np.ndarray, b: float | np.ndarray, mode: AngleMode = "symmetric"):
    """Smallest absolute difference between angles ``a`` and ``b`` (radians, broadcasting).

    ``mode="symmetric"`` compares modulo ``pi`` (parallel-jaw ground truth), giving a value in
    ``[0, pi/2]``; ``mode="directional"`` compares on the circle modulo ``2*pi`` (one-directional
    three-finger labels), giving a value in ``[0, pi]``.
    """
    if mode == "symmetric":
        return circular_difference(a, b, math.pi)
    if mode == "directional":
        return circular_difference(a, b, TWO_PI)
    raise ValueError(f"angle mode must be 'symmetric' or 'directional', got {mode!r}")


def direction(angle) -> np.ndarray:
    """Unit vector ``(dx, dy)`` in pixel coordinates of an on-screen counter-clockwise angle:
    ``(cos a, -sin a)`` (``y`` points down). An array of angles gives ``[..., 2]``."""
    if np.ndim(angle) == 0:
        a = float(angle)
        return np.array([math.cos(a), -math.sin(a)])
    a = np.asarray(angle, dtype=np.float64)
    return np.stack([np.cos(a), -np.sin(a)], axis=-1)


def normal(angle) -> np.ndarray:
    """:func:`direction` turned by +90 degrees on screen: ``(-sin a, -cos a)``, ``[..., 2]``.

    For a triangle it points along the base from its midpoint; for a rectangle along the jaw.
    """
    u = direction(angle)
    return np.stack([u[..., 1], -u[..., 0]], axis=-1)


def _check_finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return value


@dataclass(frozen=True)
class GraspRectangle:
    """A grasp rectangle ``(x, y, angle, opening, jaw)`` in pixels and radians.

    ``(x, y)`` is the centre (x = column, y = row); ``angle`` is the closing direction,
    counter-clockwise on screen; ``opening`` is the side along ``angle`` (gripper stroke) and
    ``jaw`` the side perpendicular to it.
    """

    x: float
    y: float
    angle: float
    opening: float
    jaw: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "angle", "opening", "jaw"):
            object.__setattr__(self, name, _check_finite(name, getattr(self, name)))
        if self.opening < 0 or self.jaw < 0:
            raise ValueError(
                f"rectangle opening and jaw must be >= 0, got opening={self.opening}, jaw={self.jaw}"
            )

    @property
    def center(self) -> tuple[float, float]:
        return (self.x, self.y)

    def corners(self) -> np.ndarray:
        """The 4 corners as a ``(4, 2)`` array of ``(x, y)``, in Cornell order.

        Corner 0 -> 1 runs along the opening (direction ``angle``), 1 -> 2 along the jaw.
        """
        return rectangle_corners_array(self.as_array()[None])[0]

    def polygon(self):
        """The rectangle as a :class:`shapely.Polygon` in pixel coordinates."""
        from shapely.geometry import Polygon

        return Polygon(self.corners())

    def as_array(self) -> np.ndarray:
        """``[x, y, angle, opening, jaw]`` as float64."""
        return np.array([self.x, self.y, self.angle, self.opening, self.jaw])

    def to_triangle(
        self, base: float = DEFAULT_BASE_PX, score: float | None = None
    ) -> TriangleGrasp:
        """The triangle with the same centre, direction ``angle`` and height ``opening``."""
        return TriangleGrasp(self.x, self.y, self.angle, self.opening, base=base, score=score)

    @classmethod
    def from_cornell_corners(
        cls, corners: np.ndarray | Sequence[Sequence[float]]
    ) -> GraspRectangle:
        """Rectangle from Cornell's 4 vertices (``(4, 2)`` of ``(x, y)``, in file order).

        Vertex 0 -> 1 is the opening direction (its length is the opening), 1 -> 2 the jaw.
        The angle is ``atan2(-dy, dx)`` of 0 -> 1, wrapped into ``[-pi/2, pi/2)`` since
        parallel-jaw rectangles are symmetric.
        """
        pts = np.asarray(corners, dtype=np.float64)
        if pts.shape != (4, 2):
            raise ValueError(f"a Cornell rectangle needs 4 (x, y) vertices, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("Cornell rectangle has non-finite (NaN) coordinates")
        dx, dy = pts[1] - pts[0]
        angle = normalize_symmetric_angle(math.atan2(-dy, dx))
        opening = float(np.hypot(dx, dy))
        jaw = float(np.hypot(*(pts[2] - pts[1])))
        cx, cy = pts.mean(axis=0)
        return cls(float(cx), float(cy), angle, opening, jaw)

    def to_cornell_corners(self) -> np.ndarray:
        """Cornell's 4 vertices, ``(4, 2)`` of ``(x, y)``; see :meth:`from_cornell_corners`."""
        return self.corners()

    @classmethod
    def from_jacquard(cls, x: float, y: float, theta_deg: float, opening: float, jaw: float):
        """Rectangle from a Jacquard ``grasps.txt`` record ``x;y;theta;opening;jaws``.

        Jacquard's ``theta`` is in degrees and clockwise on screen (mirrored, because ``y``
        points down), so it is negated into this package's counter-clockwise convention and
        wrapped into ``[-pi/2, pi/2)``.
        """
        angle = normalize_symmetric_angle(-math.radians(float(theta_deg)))
        return cls(float(x), float(y), angle, float(opening), float(jaw))

    def to_jacquard(self) -> tuple[float, float, float, float, float]:
        """``(x, y, theta_deg, opening, jaw)`` in Jacquard's mirrored-degree convention.

        Jacquard grasps are parallel-jaw, so ``theta`` is given modulo 180 degrees, in the real
        files' range ``(-90, 90]`` (the inverse of :meth:`from_jacquard`).
        """
        theta = -math.degrees(normalize_symmetric_angle(self.angle))
        return (self.x, self.y, theta, self.opening, self.jaw)


@dataclass(frozen=True)
class TriangleGrasp:
    """An oriented base-fixed triangle ``G = {x, y, width, theta, base}`` (paper eq. 1).

    * ``(x, y)``: centre of the triangle's height in pixels (x = column, y = row).
    * ``theta``: direction of the height from the centre towards the apex (single-finger side),
      radians counter-clockwise on screen, normalised into ``[0, 2*pi)``; unit vector
      ``(cos theta, -sin theta)``.
    * ``width``: the height ``omega``, i.e. the gripper opening in pixels (``>= 0``).
    * ``base``: the base ``d`` (two-finger side) in pixels, 40 by default.
    * ``score``: optional confidence in ``[0, 1]``.
    """

    x: float
    y: float
    theta: float
    width: float
    base: float = DEFAULT_BASE_PX
    score: float | None = None

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta", "width", "base"):
            object.__setattr__(self, name, _check_finite(name, getattr(self, name)))
        if self.width < 0:
            raise ValueError(f"grasp width (triangle height) must be >= 0, got {self.width}")
        if self.base < 0:
            raise ValueError(f"triangle base must be >= 0, got {self.base}")
        object.__setattr__(self, "theta", normalize_angle(self.theta))
        if self.score is not None:
            object.__setattr__(self, "score", _check_finite("score", self.score))

    @property
    def center(self) -> tuple[float, float]:
        return (self.x, self.y)

    @property
    def apex(self) -> np.ndarray:
        """Single-finger point ``(x, y)``: the centre plus half the height along ``theta``."""
        return np.array([self.x, self.y]) + direction(self.theta) * (self.width / 2.0)

    @property
    def base_midpoint(self) -> np.ndarray:
        """Middle of the two-finger side ``(x, y)``: the centre minus half the height."""
        return np.array([self.x, self.y]) - direction(self.theta) * (self.width / 2.0)

    @property
    def base_corners(self) -> np.ndarray:
        """The two finger points of the two-finger side, ``(2, 2)`` of ``(x, y)``."""
        perp = normal(self.theta) * (self.base / 2.0)
        mid = self.base_midpoint
        return np.stack([mid + perp, mid - perp])

    def vertices(self) -> np.ndarray:
        """``(3, 2)`` array: apex, then the two base corners, as ``(x, y)``."""
        return np.vstack([self.apex[None], self.base_corners])

    def polygon(self):
        """The triangle as a :class:`shapely.Polygon` in pixel coordinates."""
        from shapely.geometry import Polygon

        return Polygon(self.vertices())

    def to_rectangle(self, jaw: float | None = None) -> GraspRectangle:
        """The grasp rectangle with this centre, angle ``theta`` and opening ``width``.

        ``jaw`` defaults to the triangle base ``d``; pass ``width / 2`` to match the jaw size the
        field's public evaluation code uses.
        """
        return GraspRectangle(
            self.x, self.y, self.theta, self.width, self.base if jaw is None else jaw
        )

    def flipped(self) -> TriangleGrasp:
        """The same centre and width with the single- and two-finger sides swapped."""
        return TriangleGrasp(
            self.x, self.y, self.theta + math.pi, self.width, self.base, self.score
        )

    def as_dict(self) -> dict[str, float]:
        """``{"x", "y", "theta", "width", "score"}`` as used in prediction JSON files."""
        out = {"x": self.x, "y": self.y, "theta": self.theta, "width": self.width}
        if self.score is not None:
            out["score"] = self.score
        if self.base != DEFAULT_BASE_PX:
            out["base"] = self.base
        return out

    @classmethod
    def from_dict(cls, record: dict) -> TriangleGrasp:
        """Inverse of :meth:`as_dict`; requires ``x``, ``y``, ``theta``, ``width``."""
        missing = [k for k in ("x", "y", "theta", "width") if k not in record]
        if missing:
            raise ValueError(
                f"grasp record {record!r} lacks {missing}; expected x, y, theta, width"
            )
        return cls(
            record["x"],
            record["y"],
            record["theta"],
            record["width"],
            base=DEFAULT_BASE_PX if record.get("base") is None else record["base"],
            score=record.get("score"),
        )


def rectangle_corners_array(rects: np.ndarray) -> np.ndarray:
    """Vectorised corners of ``(N, 5)`` rectangles ``[x, y, angle, opening, jaw]``: ``(N, 4, 2)``.

    Same corner order as :meth:`GraspRectangle.corners`.
    """
    rects = np.asarray(rects, dtype=np.float64).reshape(-1, 5)
    x, y, a, o, j = rects.T
    u = direction(a).reshape(-1, 2) * (o / 2.0)[:, None]
    n = normal(a).reshape(-1, 2) * (j / 2.0)[:, None]
    c = np.stack([x, y], axis=1)
    # vertex 0 -> 1 along the opening, 1 -> 2 against the normal (Cornell's vertex order)
    return np.stack([c - u + n, c + u + n, c + u - n, c - u - n], axis=1)
