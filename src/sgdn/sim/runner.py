"""Many trials: scenes per seed, a policy, optional worker processes, the summary.

Trial ``i`` of a run seeded ``seed`` uses the scene seed :func:`sgdn.data.synth.scene_seed`
``(seed, i)``; a one-way trial tries the layouts ``scene_seed(that, k)`` for ``k = 0, 1, ...``
until one is one-directional twice: in the generator's label of the layout
(:func:`sgdn.sim.oracle.layout_is_one_way`) and in the rendered scene, where the oracle must
find feasible grasps and none that also fits turned by ``pi``
(:attr:`sgdn.sim.oracle.OracleGrasps.one_way`: the render's perspective and depth let the
oracle turn about 7 in 10 of the label-one-way layouts, which are then not one-way for the
simulated gripper). Camera noise and the policy's own randomness come from generators spawned
from the scene seed, so a trial's result does not depend on which process runs it or in which
order.

Parallel trials run in worker processes (``forkserver`` where the platform has it, else
``spawn``); a model policy given as a checkpoint path loads its own copy in each worker, one
PyTorch thread each. Spread over many machines, the same per-index trial function maps onto an
existing engine unchanged, e.g. Ray: ``ray.get([ray.remote(run_trial).remote(i, ...) for i in
range(num)])`` with the checkpoint on shared storage; nothing here implements that.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from sgdn.data.synth import scene_seed
from sgdn.sim.media import FrameRecorder, frame_interval, write_contact_sheet, write_video
from sgdn.sim.observe import Observation, observe
from sgdn.sim.oracle import layout_is_one_way, oracle_grasps
from sgdn.sim.policies import CANDIDATES, ModelPolicy, Policy, clearance_px, make_policy
from sgdn.sim.report import summarize
from sgdn.sim.scene import build_scene
from sgdn.sim.settings import SimSettings
from sgdn.sim.trial import TrialOutcome, execute_grasp
from sgdn.sim.world import World

_WORKER: dict = {}  # per process: policy, settings, video folder and count
WORKER_PRELOAD = ("sgdn.sim.runner", "sgdn.detect.detector")  # imported once, before forking


def prepare_scene(trial_seed: int, settings: SimSettings) -> tuple[World, Observation, int, int]:
    """The trial's world and observation, the scene seed used and how many layouts were tried."""
    attempts = settings.scene.one_way_attempts if settings.scene.kind == "one-way" else 1
    for attempt in range(attempts):
        seed = trial_seed if attempts == 1 else scene_seed(trial_seed, attempt)
        if attempts > 1 and not layout_is_one_way(seed, settings):
            continue
        world = World(build_scene(seed, settings), settings)
        observation = observe(world, _generators(seed)[0])
        if attempts == 1 or oracle_grasps(observation.mask, observation.depth, settings).one_way:
            return world, observation, seed, attempt + 1
        world.close()
    raise RuntimeError(
        f"no one-way scene among {attempts} layouts of trial seed {trial_seed}; "
        "raise scene.one_way_attempts"
    )


def _generators(seed: int) -> list[np.random.Generator]:
    """Independent generators for the camera noise and the policy, from the scene seed."""
    return [np.random.default_rng(s) for s in np.random.SeedSequence(int(seed)).spawn(2)]


def _object_kind(world: World, observation: Observation, outcome: TrialOutcome, grasp) -> str:
    """The held object's kind, else the kind under (or nearest to) the grasp centre, else the
    only object's kind, else ``"none"``."""
    objects = world.scene.objects
    if outcome.held is not None:
        return objects[outcome.held].kind
    if grasp is not None and observation.mask is not None:
        rows, cols = np.nonzero(observation.mask)
        if rows.size:
            nearest = np.argmin((cols - grasp.x) ** 2 + (rows - grasp.y) ** 2)
            return world.scene.object_kind(int(observation.mask[rows[nearest], cols[nearest]]))
    graspable = [o for o in objects if o.mask_id > 0]
    return graspable[0].kind if len(graspable) == 1 else "none"


def run_trial(index: int, seed: int, policy: Policy, settings: SimSettings, video=None) -> dict:
    """Trial ``index`` of a run seeded ``seed``: the JSON record (and ``_rgb``, the observed
    image, for the contact sheet). ``video``: a folder to write this trial's video to."""
    trial_seed = scene_seed(seed, index)
    world, observation, used_seed, attempts = prepare_scene(trial_seed, settings)
    try:
        seen = observation if policy.uses_truth else observation.without_truth()
        proposal = policy.propose(seen, _generators(used_seed)[1])
        recorder = FrameRecorder() if video is not None else None
        outcome = execute_grasp(
            world, proposal.pose, recorder, frame_interval(settings.trial.timestep_s)
        )
        if recorder is not None and recorder.frames:
            write_video(recorder.frames, Path(video) / f"trial_{index:04d}")
        kind = _object_kind(world, observation, outcome, proposal.grasp)
        objects = [o.kind for o in world.scene.objects]
    finally:
        world.close()
    return {
        "index": index,
        "seed": used_seed,
        "trial_seed": trial_seed,
        "scene_attempts": attempts,
        "object_kind": kind,
        "objects": objects,
        "grasp": proposal.grasp.as_dict() if proposal.grasp is not None else None,
        "pose": proposal.pose.as_dict() if proposal.pose is not None else None,
        "outcome": "success" if outcome.success else "failure",
        "reason": outcome.reason,
        "detail": proposal.note if proposal.pose is None else outcome.detail,
        "rise_m": outcome.rise_m,
        "max_object_speed": outcome.max_speed,
        "_rgb": observation.rgb,
    }


def _set_worker(policy: Policy, settings: SimSettings, video_dir, num_videos: int) -> None:
    _WORKER.update(policy=policy, settings=settings, video_dir=video_dir, num_videos=num_videos)


def _init_worker(*args) -> None:
    import torch

    torch.set_num_threads(1)  # the processes share the cores; one thread each
    _set_worker(*args)


def _work(job: tuple[int, int]) -> dict:
    index, seed = job
    video = _WORKER["video_dir"] if index < _WORKER["num_videos"] else None
    return run_trial(index, seed, _WORKER["policy"], _WORKER["settings"], video)


def _as_policy(policy, settings: SimSettings, checkpoint, opening=None, candidates=None,
               direction_floor=None) -> Policy:  # fmt: skip
    if isinstance(policy, str):
        chosen = {} if candidates is None else {"candidates": candidates}
        return make_policy(
            policy, settings, checkpoint=checkpoint, opening=opening,
            direction_floor=direction_floor, **chosen,
        )  # fmt: skip
    if hasattr(policy, "detect"):  # a GraspDetector
        return ModelPolicy(detector=policy)
    if hasattr(policy, "propose"):
        return policy
    raise TypeError(
        f"run_trials needs a policy name, a Policy or a GraspDetector, got {type(policy).__name__}"
    )


def _worker_context():
    """``forkserver`` (a clean server process forks the workers: no OpenGL context or thread
    of this process is copied into them, which hung forked workers) with the simulator and
    the detector preloaded, else ``spawn``."""
    if "forkserver" not in multiprocessing.get_all_start_methods():
        return multiprocessing.get_context("spawn")
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(list(WORKER_PRELOAD))
    return context


def _map(jobs, workers: int, init_args, progress) -> list[dict]:
    records = []
    if workers <= 1:
        _set_worker(*init_args)
        iterator = map(_work, jobs)
    else:
        pool = _worker_context().Pool(workers, initializer=_init_worker, initargs=init_args)
        iterator = pool.imap_unordered(_work, jobs)
    try:
        for record in iterator:
            records.append(record)
            if progress is not None:
                progress(len(records), len(jobs))
    finally:
        if workers > 1:
            pool.close()
            pool.join()
    return sorted(records, key=lambda r: r["index"])


def run_trials(
    policy,
    num: int,
    seed: int = 0,
    settings: SimSettings | None = None,
    workers: int = 1,
    checkpoint: str | Path | None = None,
    video_dir: str | Path | None = None,
    num_videos: int = 3,
    progress: Callable[[int, int], None] | None = None,
    opening: str | None = None,
    candidates: int | None = None,
    direction_floor: float | None = None,
) -> dict:
    """Run ``num`` trials and summarise them (:func:`sgdn.sim.report.summarize`).

    ``policy``: a name (``model``, ``flipped``, ``symmetric`` with ``checkpoint``; ``oracle``,
    ``random``), a :class:`~sgdn.sim.policies.Policy`, or a ``GraspDetector``. ``workers > 1``
    runs trials in that many processes (a script that calls this needs the usual
    ``if __name__ == "__main__":`` guard: workers re-import it).
    ``video_dir`` gets videos of the first ``num_videos`` trials and ``contact_sheet.png``.
    ``opening``: how a checkpoint's detector reads openings, ``candidates``: how many of its
    peaks it checks for clear fingertips, ``direction_floor``: the probability a direction of a
    checked peak must exceed (model policies by name; None: the defaults,
    :func:`sgdn.sim.policies.make_policy`). The result has ``success_rate``, ``ci95``,
    ``num_trials``, ``per_reason``, ``per_kind``, ``per_trial``, ``settings`` and, for model
    policies, ``opening``, ``candidates`` and ``direction_floor``.
    """
    settings = settings or SimSettings()
    if num < 1 or workers < 1:
        raise ValueError(f"need num >= 1 and workers >= 1, got num={num}, workers={workers}")
    policy = _as_policy(policy, settings, checkpoint, opening, candidates, direction_floor)
    started = time.perf_counter()
    jobs = [(index, int(seed)) for index in range(int(num))]
    video = str(video_dir) if video_dir is not None else None
    records = _map(jobs, int(workers), (policy, settings, video, num_videos), progress)
    images = [record.pop("_rgb") for record in records]
    if video is not None:
        write_contact_sheet(Path(video) / "contact_sheet.png", images, records)
    meta = {
        "policy": policy.name,
        "gripper": settings.gripper.kind,
        "scenes": settings.scene.kind,
        "seed": int(seed),
        "workers": int(workers),
        "wall_seconds": time.perf_counter() - started,
        "settings": settings.as_dict(),
    }
    if isinstance(policy, ModelPolicy):
        meta["opening"] = policy.opening
        meta["candidates"] = policy.candidates
        meta["direction_floor"] = policy.direction_floor
    return summarize(records, meta)


def demo_metrics(detector, num: int = 30, seed: int = 0) -> dict:
    """A short trial run of a trained detector for ``sgdn demo``'s ``metrics.json``: ``num``
    trials on "all" scenes with the three-finger gripper, in this process (about 0.3 s a
    trial on a 2-core CPU), with the candidates and clearance of ``sgdn sim``'s model policy
    (a copy of ``detector`` sharing its network). Keys: ``sim_success_rate``, ``sim_ci95``,
    ``sim_num_trials``, ``sim_seconds``, ``sim_per_reason``."""
    settings = SimSettings()
    checked = detector.with_settings(candidates=CANDIDATES, clearance_px=clearance_px(settings))
    summary = run_trials(checked, num, seed=seed, settings=settings, workers=1)
    return {
        "sim_success_rate": summary["success_rate"],
        "sim_ci95": summary["ci95"],
        "sim_num_trials": summary["num_trials"],
        "sim_seconds": summary["wall_seconds"],
        "sim_per_reason": summary["per_reason"],
    }
