"""Simulated grasp trials in MuJoCo: does the detected grasp hold the object?

End to end as a robot runs it: the top camera's RGB-D image -> a policy (the trained
:class:`~sgdn.detect.detector.GraspDetector`, or a baseline) -> triangle -> 7D pose
(:mod:`sgdn.pose`) -> a simulated three-finger or parallel gripper that approaches, closes,
lifts and holds. Modules, bottom up: :mod:`~sgdn.sim.settings` (every setting, SI units),
:mod:`~sgdn.sim.backend` (headless OpenGL), :mod:`~sgdn.sim.gripper`, :mod:`~sgdn.sim.scene`,
:mod:`~sgdn.sim.render`, :mod:`~sgdn.sim.world`, :mod:`~sgdn.sim.observe`,
:mod:`~sgdn.sim.oracle`, :mod:`~sgdn.sim.policies`, :mod:`~sgdn.sim.trial`,
:mod:`~sgdn.sim.media`, :mod:`~sgdn.sim.report`, :mod:`~sgdn.sim.runner`.

>>> from sgdn.sim import run_trials  # doctest: +SKIP
>>> result = run_trials("model", 20, seed=0, checkpoint="demo_out/checkpoint.pt")  # doctest: +SKIP
>>> result["success_rate"], result["ci95"]  # doctest: +SKIP

Importing this package does not import MuJoCo; :func:`run_trials` does.
"""

from __future__ import annotations

from sgdn.sim.settings import (
    CameraSettings,
    GripperSettings,
    SceneSettings,
    SimSettings,
    TrialSettings,
)

__all__ = [
    "CameraSettings",
    "GripperSettings",
    "SceneSettings",
    "SimSettings",
    "TrialSettings",
    "run_trials",
]


def __getattr__(name: str):
    if name == "run_trials":
        from sgdn.sim.runner import run_trials

        return run_trials
    raise AttributeError(f"module 'sgdn.sim' has no attribute {name!r}")
