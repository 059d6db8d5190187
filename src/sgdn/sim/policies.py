"""Grasp policies: an observation in, one grasp and its 7D pose out (or an explicit none).

Every policy sees the top camera's RGB and metric depth (:class:`~sgdn.sim.observe.Observation`);
only the oracle also sees the true object mask. Poses come from :func:`sgdn.pose.grasp_to_pose`
in the world frame with the table's normal as the approach (``top_down``), as a robot with a
calibrated camera over a known table would compute them.

* ``model``: the detector's best grasp (``GraspDetector.detect``: image -> triangle -> pose),
  by default the first of its :data:`CANDIDATES` most confident peaks, in any direction the
  network gives more than :data:`sgdn.detect.detector.DIRECTION_FLOOR`, whose fingertips are
  clear in the depth image (the gripper's pre-grasp margin included);
* ``flipped``: the model's grasp turned by ``pi`` (single finger and base swapped);
* ``symmetric``: the model's grasp or its flip, chosen at random (a detector that cannot tell
  the two apart);
* ``symmetric-checked``: the detector read modulo ``pi`` as a parallel-jaw detector with a good
  post-processor would be: the same peaks as ``model``, each in its best direction and turned
  by ``pi`` in random order, the first whose fingertips are clear in depth (the model's check);
* ``oracle``: the geometric labeller's best grasp on the true mask (:mod:`sgdn.sim.oracle`);
* ``random``: a random centre on a raised depth pixel, random direction and opening.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from sgdn.data.labeller import occupancy_from
from sgdn.detect.opening import DEFAULT_OPENING, OPENINGS
from sgdn.geometry import TriangleGrasp
from sgdn.pose import GripperPose, grasp_to_pose
from sgdn.sim.observe import Observation
from sgdn.sim.oracle import gripper_pixels, oracle_grasps
from sgdn.sim.settings import POLICIES, SimSettings

MODEL_POLICIES = POLICIES[:4]  # the ones that run the trained detector
TURNS = {"model": "none", "flipped": "flip", "symmetric": "random", "symmetric-checked": "checked"}
"""Each model policy's ``turn`` of :class:`ModelPolicy`."""
CANDIDATES = 10  # peaks a model policy checks for clear fingertips ("Simulated grasp trials")


@dataclass(frozen=True)
class Proposal:
    """A policy's answer: the grasp (image pixels) and its pose, or both None and ``note``."""

    grasp: TriangleGrasp | None
    pose: GripperPose | None
    note: str = ""


class Policy(Protocol):
    name: str
    uses_truth: bool  # True only for the oracle: it is handed the true mask

    def propose(self, observation: Observation, rng: np.random.Generator) -> Proposal: ...


def _pose(grasp: TriangleGrasp, observation: Observation) -> Proposal:
    try:
        pose = grasp_to_pose(
            grasp,
            observation.depth,
            observation.intrinsics,
            camera_to_world=observation.camera_to_world,
            top_down=True,
        )
    except ValueError as error:  # no valid depth near the grasp: the robot cannot go there
        return Proposal(None, None, f"no pose for the grasp: {error}")
    return Proposal(grasp, pose)


class ModelPolicy:
    """The trained detector, optionally turned (``turn``: ``none``, ``flip``, ``random``, or
    ``checked``: read modulo pi, both turns checked against depth; module docstring).

    Give ``detector`` (a :class:`sgdn.detect.detector.GraspDetector`) or ``checkpoint`` (a
    path, loaded on the CPU on first use: worker processes load their own copy); ``opening``
    (one of :data:`sgdn.detect.opening.OPENINGS`, None: the detector's default) is how a loaded
    checkpoint's detector reads grasp openings (a given detector keeps its own);
    ``candidates`` and ``clearance_px`` (the gripper's pre-grasp margin in pixels at the table)
    are the loaded detector's: grasps whose fingertips are clear in the depth image first
    (:class:`~sgdn.detect.detector.GraspDetector`; 1: the most confident point alone), each
    peak with the directions more probable than ``direction_floor`` (None: the detector's
    default).
    """

    uses_truth = False

    def __init__(
        self,
        detector=None,
        checkpoint: str | Path | None = None,
        turn: str = "none",
        opening: str | None = None,
        candidates: int = 1,
        clearance_px: float = 0.0,
        direction_floor: float | None = None,
    ):
        if (detector is None) == (checkpoint is None):
            raise ValueError("a model policy needs exactly one of detector= or checkpoint=")
        if turn not in TURNS.values():
            raise ValueError(f"turn must be one of {list(TURNS.values())}, got {turn!r}")
        if opening is not None and (detector is not None or opening not in OPENINGS):
            raise ValueError(
                f"opening= is for a checkpoint's detector and one of {OPENINGS}, got {opening!r}"
                + (" with a detector (set its opening instead)" if detector is not None else "")
            )
        if not (isinstance(candidates, int) and candidates >= 1) or not clearance_px >= 0:
            raise ValueError(
                f"need candidates >= 1 and clearance_px >= 0, got {candidates!r}, {clearance_px!r}"
            )
        if checkpoint is not None and not Path(checkpoint).is_file():
            raise FileNotFoundError(f"checkpoint {checkpoint} does not exist")
        self.checkpoint = None if checkpoint is None else str(checkpoint)
        self._detector = detector
        self.turn = turn
        self._opening = opening
        self._candidates, self.clearance_px = candidates, float(clearance_px)
        if direction_floor is not None and detector is not None:
            raise ValueError("direction_floor= is for a checkpoint's detector (set the detector's)")
        if direction_floor is not None and not 0 <= direction_floor < 1:
            raise ValueError(f"direction_floor must be in [0, 1), got {direction_floor!r}")
        self._direction_floor = direction_floor
        self.name = {t: name for name, t in TURNS.items()}[turn]

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        if self.checkpoint is not None:  # a worker reloads the file rather than unpickling
            state["_detector"] = None
        return state

    @property
    def opening(self) -> str:
        """How the detector reads openings (:data:`sgdn.detect.opening.OPENINGS`)."""
        if self._detector is not None:
            return self._detector.opening
        return DEFAULT_OPENING if self._opening is None else self._opening

    @property
    def candidates(self) -> int:
        """How many peaks the detector checks for clear fingertips (1: none)."""
        return self._candidates if self._detector is None else self._detector.candidates

    @property
    def direction_floor(self) -> float:
        """Below this probability a peak's directions are not checked (the detector's)."""
        if self._detector is not None:
            return self._detector.direction_floor
        if self._direction_floor is not None:
            return float(self._direction_floor)
        from sgdn.detect.detector import DIRECTION_FLOOR

        return DIRECTION_FLOOR

    @property
    def detector(self):
        if self._detector is None:
            from sgdn.detect.detector import GraspDetector

            chosen = {} if self._opening is None else {"opening": self._opening}
            if self._direction_floor is not None:
                chosen["direction_floor"] = self._direction_floor
            self._detector = GraspDetector.from_checkpoint(
                self.checkpoint, device="cpu", candidates=self._candidates,
                clearance_px=self.clearance_px, **chosen,
            )  # fmt: skip
        return self._detector

    def propose(self, observation: Observation, rng: np.random.Generator) -> Proposal:
        if self.turn == "checked":
            return self._propose_modulo_pi(observation, rng)
        detection = self.detector.detect(
            observation.rgb,
            depth=observation.depth,
            intrinsics=observation.intrinsics,
            top_k=1,
            camera_to_world=observation.camera_to_world,
            top_down=True,
        )
        grasp = detection.best
        if grasp is None:
            return Proposal(None, None, "the model found no pixel above its confidence threshold")
        flip = self.turn == "flip" or (self.turn == "random" and bool(rng.integers(2)))
        if flip:  # the same pose computation as the detector's, for the turned triangle
            return _pose(grasp.flipped(), observation)
        pose = detection.poses[0]
        if pose is None:
            return Proposal(None, None, f"no pose for the grasp: {detection.pose_errors[0]}")
        return Proposal(grasp, pose)

    def _propose_modulo_pi(self, observation: Observation, rng: np.random.Generator) -> Proposal:
        """``symmetric-checked``: the :attr:`candidates` most confident peaks, each in its best
        direction and turned by pi (in random order: the network's preference is not used),
        openings read as the detector reads them, the first clear one in depth (else the
        first)."""
        from sgdn.detect.opening import fingers_clear
        from sgdn.detect.postprocess import read_openings

        detector = self.detector
        peaks = detector.with_settings(candidates=1, opening="network").detect(
            observation.rgb, depth=observation.depth, top_k=self.candidates
        )
        if not peaks.grasps:
            return Proposal(None, None, "the model found no pixel above its confidence threshold")
        turns = []
        for grasp in peaks.grasps:
            pair = [grasp, grasp.flipped()]
            turns.extend(pair[::-1] if rng.integers(2) else pair)
        depth, shape = observation.depth, observation.rgb.shape[:2]
        turns = read_openings(turns, depth, shape, None, detector.opening)
        free = fingers_clear(turns, depth, shape, None, self.clearance_px)
        return _pose(turns[int(np.argmax(free))], observation)


class OraclePolicy:
    """The geometric labeller's best grasp on the true mask and depth."""

    name = "oracle"
    uses_truth = True

    def __init__(self, settings: SimSettings) -> None:
        self.settings = settings

    def propose(self, observation: Observation, rng: np.random.Generator) -> Proposal:
        if observation.mask is None:
            raise ValueError("the oracle needs the observation's true mask")
        found = oracle_grasps(observation.mask, observation.depth, self.settings)
        grasp = found.best(gripper_pixels(self.settings).base_px)
        if grasp is None:
            return Proposal(None, None, "the labeller found no feasible grasp")
        return _pose(grasp, observation)


class RandomPolicy:
    """A random grasp on something raised above the table (from depth alone)."""

    name = "random"
    uses_truth = False

    def __init__(self, settings: SimSettings) -> None:
        self.settings = settings

    def propose(self, observation: Observation, rng: np.random.Generator) -> Proposal:
        rows, cols = np.nonzero(occupancy_from(None, observation.depth) > 0)
        if rows.size == 0:
            return Proposal(None, None, "nothing stands out of the table in the depth map")
        pick = int(rng.integers(rows.size))
        gripper = gripper_pixels(self.settings)
        width = float(rng.uniform(4 * gripper.finger_radius_px, gripper.max_opening_px / 2))
        theta = float(rng.uniform(0, 2 * math.pi))
        grasp = TriangleGrasp(float(cols[pick]), float(rows[pick]), theta, width, gripper.base_px)
        return _pose(grasp, observation)


def clearance_px(settings: SimSettings) -> float:
    """The simulated gripper's pre-grasp margin (how much wider than the grasp it opens, a
    side) in pixels at the table."""
    return settings.gripper.pregrasp_margin_m * settings.pixels_per_metre


def make_policy(
    name: str,
    settings: SimSettings,
    checkpoint: str | Path | None = None,
    detector=None,
    opening: str | None = None,
    candidates: int = CANDIDATES,
    direction_floor: float | None = None,
) -> Policy:
    """The policy called ``name`` (one of :data:`POLICIES`); model policies need a
    ``checkpoint`` path or a ``detector`` (``opening``, ``candidates``, ``direction_floor``: see
    :class:`ModelPolicy`, whose pre-grasp clearance is the settings' gripper's; the other
    policies do not read them)."""
    if name in MODEL_POLICIES:
        if checkpoint is None and detector is None:
            raise ValueError(
                f"policy {name!r} needs a trained model: pass --checkpoint CKPT or --model NAME"
            )
        return ModelPolicy(
            detector=detector, checkpoint=checkpoint, turn=TURNS[name], opening=opening,
            candidates=candidates, clearance_px=clearance_px(settings),
            direction_floor=direction_floor,
        )  # fmt: skip
    if name == "oracle":
        return OraclePolicy(settings)
    if name == "random":
        return RandomPolicy(settings)
    raise ValueError(f"unknown policy {name!r}; known: {', '.join(POLICIES)}")
