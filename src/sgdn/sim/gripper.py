"""The simulated grippers, generated from :class:`~sgdn.sim.settings.GripperSettings`.

Gripper frame (as :class:`sgdn.pose.GripperPose`): ``x`` closes towards the single finger,
``y`` runs along the two-finger base, ``z`` is the approach direction; the palm sits at the
origin and the fingers hang ``finger_length_m`` along ``+z``, so their tips lie in the plane
``z = finger_length_m``.

* ``three-finger``: one finger on the apex side at ``(+o/2, 0)`` and two fingers spaced ``d``
  on the base side at ``(-o/2, +-d/2)`` for an opening ``o``, i.e. the triangle of the grasp;
* ``parallel``: two jaws (pads ``jaw_width_m`` wide along ``y``) at ``(+-o/2, 0)``.

Each side is one carriage on a slide joint along ``x`` that closes towards the centre; a
position servo drives it with its force clamped to ``max_force_n`` and joint damping of
``max_force_n / closing_speed_m_s`` (so an unobstructed finger closes at about that speed).
The palm is a free body held by a weld to a mocap body (the free-floating wrist), with
gravity compensated; only the fingers and a small palm block collide with the scene.
"""

from __future__ import annotations

import numpy as np

from sgdn.sim.settings import GripperSettings

WRIST = "wrist"  # mocap body the palm is welded to
PALM = "palm"
SIDES = ("apex", "base")  # body (and joint "<side>_slide", actuator "<side>_servo") names
PALM_HALF = (0.015, 0.015, 0.01)  # the colliding palm block above the fingers, half sizes
PARK_HEIGHT_M = 1.5  # above the camera: out of sight until a trial places the gripper
SERVO_KP = 2000.0  # N/m: saturates at the force limit for position errors over ~1 cm
GRIPPER_GROUP = 3  # geom group hidden from the observation camera
GRIPPER_RGBA = "0.35 0.35 0.4 1"


def finger_layout(settings: GripperSettings, opening_m: float) -> np.ndarray:
    """Finger axes at the tips, ``(F, 3)`` of ``(x, y, z)`` in the gripper frame (module doc):
    apex (or first jaw) first, then the base fingers (or second jaw)."""
    half, tip = opening_m / 2.0, settings.finger_length_m
    if settings.kind == "parallel":
        return np.array([[half, 0.0, tip], [-half, 0.0, tip]])
    d = settings.base_m / 2.0
    return np.array([[half, 0.0, tip], [-half, d, tip], [-half, -d, tip]])


def min_opening(settings: GripperSettings) -> float:
    """The opening of the closed gripper (finger axes touching surfaces or crossing)."""
    return 2.0 * settings.finger_radius_m


def joint_position(settings: GripperSettings, opening_m: float) -> float:
    """Slide-joint value of each side for an opening (0 = fully open, grows as it closes)."""
    opening = float(np.clip(opening_m, min_opening(settings), settings.stroke_m))
    return (settings.stroke_m - opening) / 2.0


def opening_of(settings: GripperSettings, apex_q: float, base_q: float) -> float:
    """The opening between the two sides for slide-joint values ``apex_q`` and ``base_q``."""
    return settings.stroke_m - apex_q - base_q


def _finger_geoms(settings: GripperSettings, side: str) -> str:
    r, length = settings.finger_radius_m, settings.finger_length_m
    common = f'group="{GRIPPER_GROUP}" rgba="{GRIPPER_RGBA}" mass="0.05" friction="1 0.005 0.0001"'
    if settings.kind == "parallel":
        half = (r, settings.jaw_width_m / 2.0, (length - 0.005) / 2.0)
        centre = 0.005 + half[2]
        return (
            f'<geom name="{side}_jaw" type="box" size="{half[0]} {half[1]} {half[2]}" '
            f'pos="0 0 {centre}" {common}/>'
        )
    ys = [0.0] if side == "apex" else [settings.base_m / 2.0, -settings.base_m / 2.0]
    return "".join(
        f'<geom name="{side}_finger{i}" type="capsule" size="{r}" '
        f'fromto="0 {y} 0.005 0 {y} {length - r}" {common}/>'
        for i, y in enumerate(ys)
    )


def _side_body(settings: GripperSettings, side: str) -> str:
    sign = 1.0 if side == "apex" else -1.0
    x0 = sign * settings.stroke_m / 2.0
    axis = -sign  # closes towards the centre
    travel = (settings.stroke_m - min_opening(settings)) / 2.0
    damping = settings.max_force_n / settings.closing_speed_m_s
    rail = (
        f'<geom type="box" size="{settings.stroke_m / 4} 0.004 0.004" pos="{-x0 / 2} 0 0.002" '
        f'contype="0" conaffinity="0" group="{GRIPPER_GROUP}" mass="0.01" rgba="{GRIPPER_RGBA}"/>'
    )
    return (
        f'<body name="{side}" pos="{x0} 0 0" gravcomp="1">'
        f'<joint name="{side}_slide" type="slide" axis="{axis} 0 0" range="0 {travel}" '
        f'damping="{damping}" armature="0.01"/>'
        f"{_finger_geoms(settings, side)}{rail}</body>"
    )


def gripper_xml(settings: GripperSettings) -> dict[str, str]:
    """MJCF fragments ``{"worldbody", "actuator", "equality", "contact"}`` of the gripper."""
    px, py, pz = PALM_HALF
    body = (
        f'<body name="{WRIST}" mocap="true" pos="0 0 {PARK_HEIGHT_M}"/>'
        f'<body name="{PALM}" pos="0 0 {PARK_HEIGHT_M}" gravcomp="1">'
        f'<freejoint name="{PALM}_free"/>'
        f'<geom name="{PALM}_block" type="box" size="{px} {py} {pz}" pos="0 0 {-pz}" '
        f'group="{GRIPPER_GROUP}" mass="0.5" rgba="{GRIPPER_RGBA}"/>'
        + "".join(_side_body(settings, side) for side in SIDES)
        + "</body>"
    )
    travel = (settings.stroke_m - min_opening(settings)) / 2.0
    force = settings.max_force_n
    actuators = "".join(
        f'<position name="{side}_servo" joint="{side}_slide" kp="{SERVO_KP}" '
        f'ctrlrange="0 {travel}" forcerange="{-force} {force}"/>'
        for side in SIDES
    )
    return {
        "worldbody": body,
        "actuator": actuators,
        "equality": f'<weld body1="{WRIST}" body2="{PALM}" solref="0.01 1"/>',
        "contact": f'<exclude body1="{SIDES[0]}" body2="{SIDES[1]}"/>',
    }
