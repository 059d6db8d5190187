"""One grasp trial: approach along the pose's approach axis, close, lift, hold, judge.

The wrist (a mocap body the palm is welded to) starts ``approach_m`` back along the approach
axis with the fingers open to the grasp's opening plus ``pregrasp_margin_m`` a side, moves in
until the fingertips are ``grasp_depth_m`` below the grasp point (never closer than
``table_clearance_m`` to the table, whose plane ``z = 0`` the robot knows), closes with the
force-limited servos, lifts ``lift_m`` straight up and holds ``hold_s``. Outcomes:

* ``success``: an object touched by both sides of the gripper rose at least ``success_lift_m``
  and is still touched by both sides after the hold;
* failures (:data:`REASONS`): ``no grasp detected`` (the policy gave none), ``collision on
  approach`` (the gripper touched anything before closing), ``nothing between the fingers``
  (after closing, no object touches both sides; loose clutter does not count), ``slip during
  lift`` (the object was between the fingers but did not stay up).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sgdn.pose import GripperPose
from sgdn.sim.backend import import_mujoco
from sgdn.sim.gripper import finger_layout, joint_position, opening_of
from sgdn.sim.scene import CLUTTER_KIND
from sgdn.sim.settings import SimSettings
from sgdn.sim.world import World

mujoco = import_mujoco()

NO_GRASP = "no grasp detected"
COLLISION = "collision on approach"
NOTHING_HELD = "nothing between the fingers"
SLIP = "slip during lift"
REASONS = (NO_GRASP, COLLISION, NOTHING_HELD, SLIP)
SETTLE_S = 0.05  # after the approach, the palm catches up with the wrist target
FLY_OFF_SPEED = 5.0  # m/s: an object this fast has been thrown by the solver, not moved


@dataclass(frozen=True)
class TrialOutcome:
    """How a trial ended: ``reason`` is None on success; ``held`` the index (into the
    scene's objects) of the object between the fingers; ``rise_m`` how far it rose;
    ``max_speed`` the fastest any object moved (a physics sanity check)."""

    success: bool
    reason: str | None
    detail: str
    held: int | None = None
    rise_m: float = 0.0
    opening_m: float | None = None
    max_speed: float = 0.0


@dataclass(frozen=True)
class WristPlan:
    """Where the wrist goes: rotation (columns gripper x, y, z in the world), the closing
    position, the start ``approach_m`` back along z, and the pre-grasp opening."""

    rotation: np.ndarray
    grasp: np.ndarray
    start: np.ndarray
    opening_m: float


def plan_wrist(pose: GripperPose, settings: SimSettings) -> WristPlan:
    """The wrist positions for ``pose`` (world frame) under the module's rules."""
    grip = settings.gripper
    if pose.frame != "world":
        raise ValueError("the trial needs a pose in the world frame (pass camera_to_world)")
    rotation = np.asarray(pose.rotation, np.float64)
    approach = rotation[:, 2]
    opening = float(np.clip(pose.opening + 2 * grip.pregrasp_margin_m, 0.0, grip.stroke_m))
    tips = finger_layout(grip, opening)[:, :2]  # (x, y) of each finger in the gripper frame
    tip_point = np.asarray(pose.position, np.float64) + approach * grip.grasp_depth_m
    lowest = min(float((tip_point + rotation[:, :2] @ xy)[2]) for xy in tips)
    floor = grip.table_clearance_m
    if lowest < floor:
        if approach[2] > -1e-6:
            raise ValueError(f"the approach axis {approach} does not point down at the table")
        tip_point = tip_point + approach * (floor - lowest) / approach[2]
    wrist = tip_point - approach * grip.finger_length_m
    return WristPlan(rotation, wrist, wrist - approach * settings.trial.approach_m, opening)


def place_gripper(world: World, plan: WristPlan) -> None:
    """Put the palm and the wrist target at ``plan.start``, fingers open to the plan's opening
    and held there by their servos."""
    data = world.data
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, plan.rotation.reshape(-1))
    data.qpos[world.palm_qpos : world.palm_qpos + 3] = plan.start
    data.qpos[world.palm_qpos + 3 : world.palm_qpos + 7] = quat
    data.qvel[world.palm_dof : world.palm_dof + 6] = 0.0
    data.mocap_pos[world.wrist_mocap] = plan.start
    data.mocap_quat[world.wrist_mocap] = quat
    q = joint_position(world.settings.gripper, plan.opening_m)
    for address, servo in zip(world.slide_qpos, world.servos, strict=True):
        data.qpos[address] = q
        data.ctrl[servo] = q
    mujoco.mj_forward(world.model, data)


class _Run:
    """The motion of one trial on a :class:`World`, with an optional per-step observer."""

    def __init__(self, world: World, observer: Callable[[World], None] | None, every: int):
        self.world, self.observer, self.every = world, observer, max(1, every)
        self.steps, self.max_speed = 0, 0.0

    def step(self, count: int = 1) -> None:
        for _ in range(count):
            self.world.step()
            self.steps += 1
            if self.steps % 10 == 0:
                self.max_speed = max(
                    self.max_speed, float(self.world.object_speeds().max(initial=0))
                )
            if self.observer is not None and self.steps % self.every == 0:
                self.observer(self.world)

    def move(self, start: np.ndarray, end: np.ndarray, speed: float) -> list:
        """Move the wrist target in a straight line; the contacts seen on the way."""
        dt = self.world.model.opt.timestep
        count = max(1, math.ceil(float(np.linalg.norm(end - start)) / speed / dt))
        touched = list(self.world.gripper_contacts())
        for k in range(1, count + 1):
            self.world.data.mocap_pos[self.world.wrist_mocap] = start + (end - start) * (k / count)
            self.step()
            if not touched:
                touched = self.world.gripper_contacts()
        return touched

    def held_objects(self) -> list[int]:
        """Scene objects touched by both sides of the gripper."""
        sides: dict[int, set[int]] = {0: set(), 1: set()}
        for part, owner, _ in self.world.gripper_contacts():
            if part in sides and owner >= 10:
                sides[part].add(owner - 10)
        return sorted(sides[0] & sides[1])


def _describe(world: World, owner: int) -> str:
    if owner >= 10:
        return f"the {world.scene.objects[owner - 10].kind}"
    return "the table or a wall"


def execute_grasp(
    world: World,
    pose: GripperPose | None,
    observer: Callable[[World], None] | None = None,
    every: int = 10,
) -> TrialOutcome:
    """Run the trial of ``pose`` (None: the policy found no grasp) in ``world``."""
    if pose is None:
        return TrialOutcome(False, NO_GRASP, "the policy proposed no grasp")
    settings, run = world.settings, _Run(world, observer, every)
    plan = plan_wrist(pose, settings)
    place_gripper(world, plan)
    touched = run.move(plan.start, plan.grasp, settings.trial.approach_speed_m_s)
    if touched:
        what = _describe(world, touched[0][1])
        return TrialOutcome(False, COLLISION, f"a finger touched {what}", max_speed=run.max_speed)
    run.step(round(SETTLE_S / world.model.opt.timestep))
    for servo in world.servos:
        world.data.ctrl[servo] = world.model.actuator_ctrlrange[servo, 1]
    run.step(round(settings.trial.close_s / world.model.opt.timestep))
    return _lift_and_judge(world, run, plan)


def _lift_and_judge(world: World, run: _Run, plan: WristPlan) -> TrialOutcome:
    settings = world.settings
    opening = opening_of(settings.gripper, *world.slide_positions())
    held = [k for k in run.held_objects() if world.scene.objects[k].kind != CLUTTER_KIND]
    if not held:
        detail = f"the fingers closed to {1000 * opening:.0f} mm on no object"
        return TrialOutcome(False, NOTHING_HELD, detail, opening_m=opening, max_speed=run.max_speed)
    target = held[0]
    start_z = float(world.object_positions()[target, 2])
    top = plan.grasp + np.array([0.0, 0.0, settings.trial.lift_m])  # straight up
    run.move(plan.grasp, top, settings.trial.lift_speed_m_s)
    run.step(round(settings.trial.hold_s / world.model.opt.timestep))
    rise = float(world.object_positions()[target, 2]) - start_z
    kept = target in run.held_objects()
    success = kept and rise >= settings.trial.success_lift_m
    kind = world.scene.objects[target].kind
    detail = f"the {kind} rose {1000 * rise:.0f} mm and is {'still' if kept else 'no longer'} held"
    return TrialOutcome(
        success, None if success else SLIP, detail, target, rise, opening, run.max_speed
    )
