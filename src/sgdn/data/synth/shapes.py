"""The objects of synthetic scenes: unions of bars (rotated rectangles) and discs, in pixels
(``x`` = column, ``y`` = row, angles counter-clockwise on screen)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sgdn.data.synth.config import OBJECT_TYPES
from sgdn.geometry import TWO_PI, direction


@dataclass
class Part:
    """One part of an object: ``kind`` ``"bar"`` (a rotated rectangle: centre ``(x, y)``, axis
    ``angle`` counter-clockwise on screen, ``length`` along it, ``thickness`` across) or
    ``"disc"`` (centre, ``radius``), in pixels; ``graspable`` False for a mug's handle."""

    kind: str  # "bar" or "disc"
    x: float
    y: float
    angle: float = 0.0  # bar axis direction
    length: float = 0.0
    thickness: float = 0.0
    radius: float = 0.0
    graspable: bool = True


def make_object(kind: str, rng: np.random.Generator, s: float) -> list[Part]:
    """Parts of an object centred at (0, 0)."""
    a = float(rng.uniform(0, TWO_PI))
    if kind == "bar":
        return [Part("bar", 0, 0, a, rng.uniform(60, 140) * s, rng.uniform(10, 22) * s)]
    if kind == "box":
        return [Part("bar", 0, 0, a, rng.uniform(50, 90) * s, rng.uniform(30, 48) * s)]
    if kind == "disc":
        return [Part("disc", 0, 0, radius=rng.uniform(12, 30) * s)]
    if kind in ("L", "T"):
        la, lb = rng.uniform(55, 100) * s, rng.uniform(40, 80) * s
        ta, tb = rng.uniform(12, 20) * s, rng.uniform(12, 20) * s
        u, n = direction(a), direction(a + math.pi / 2)
        if kind == "L":
            corner = -u * (la / 2 - ta / 2)  # arm b starts at one end of arm a
        else:
            corner = np.zeros(2)  # the stem starts at the middle of the bar
        stem = corner + n * (lb / 2 + tb / 2 - 0.5)
        return [
            Part("bar", 0, 0, a, la, tb),
            Part("bar", float(stem[0]), float(stem[1]), a + math.pi / 2, lb, ta),
        ]
    if kind == "mug":
        radius = rng.uniform(18, 28) * s
        length, thick = rng.uniform(12, 18) * s, rng.uniform(7, 10) * s
        c = direction(a) * (radius + length / 2 - 1)
        return [
            Part("disc", 0, 0, radius=radius),
            Part("bar", float(c[0]), float(c[1]), a, length, thick, graspable=False),
        ]
    raise ValueError(f"unknown object type {kind!r}; known: {OBJECT_TYPES}")


def bar_corners(p: Part) -> np.ndarray:
    u, n = direction(p.angle) * p.length / 2, direction(p.angle + math.pi / 2) * p.thickness / 2
    c = np.array([p.x, p.y])
    return np.stack([c - u - n, c + u - n, c + u + n, c - u + n])


def draw_parts(canvas: np.ndarray, parts: list[Part], offset, value) -> None:
    import cv2

    ox, oy = offset
    for p in parts:
        if p.kind == "bar":
            pts = bar_corners(p) + [ox, oy]
            cv2.fillPoly(canvas, [np.rint(pts * 16).astype(np.int32)], value, cv2.LINE_8, 4)
        else:
            centre = (int(round((p.x + ox) * 16)), int(round((p.y + oy) * 16)))
            cv2.circle(canvas, centre, int(round(p.radius * 16)), value, -1, cv2.LINE_8, 4)


def extent(parts: list[Part]) -> float:
    reach = 0.0
    for p in parts:
        if p.kind == "bar":
            reach = max(reach, float(np.abs(bar_corners(p)).max()))
        else:
            reach = max(reach, abs(p.x) + p.radius, abs(p.y) + p.radius)
    return reach
