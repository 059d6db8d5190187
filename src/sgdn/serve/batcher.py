"""Concurrent requests batched on the device: one model, one network pass per batch.

Requests wait in a queue; when a lane is free, a single worker takes the first, then every
request already queued and, while other requests are still being read
(:meth:`MicroBatcher.arrival`), those that arrive within ``max_wait_ms`` (up to
``max_batch``), and runs them as one batch in that lane's inference thread: one network pass
(:meth:`sgdn.detect.detector.GraspDetector.detect_requests`), so the event loop keeps accepting
requests meanwhile. With several lanes (:func:`choose_lanes`) batches run side by side. A lone
request does not wait: with nothing on its way there is nothing to batch it with. Under load
the queue fills while batches run, so batches form by themselves. A batch that fails (retried
then one request at a time) fails only the requests at fault; a request whose client has gone
is dropped from its batch's answers.
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

from sgdn.detect.detector import Detection, DetectRequest


@dataclass
class _Pending:
    request: DetectRequest
    future: asyncio.Future
    queued: float = field(default_factory=time.perf_counter)


@dataclass(frozen=True)
class Answer:
    """A request's detection and how long it waited and ran (milliseconds): ``batch_ms`` the
    batch's detection."""

    detection: Detection
    queue_ms: float
    batch_ms: float
    batch_size: int


def _set_threads(threads: int | None) -> None:
    """torch's CPU threads, set in the inference thread itself (OpenMP's count is per thread)."""
    if threads is not None:
        import torch

        torch.set_num_threads(threads)


@dataclass(frozen=True)
class ThreadChoice:
    """The inference thread's torch threads, and the batch-1 milliseconds each count took."""

    threads: int
    measured_ms: dict[int, float]


LONE_GAP_S = 0.03
"""Idle seconds before each timed run when the threads of a lone request are measured: a
request that comes alone comes after the service was idle, and on a 2-core AMD machine a
second OpenMP thread woken after 30-50 ms idle slowed the demo model's batch-1 detection from
19 to 28 ms (back to back it was faster than one thread: README "The grasp service")."""


def choose_threads(
    detect: Callable[[], object],
    candidates: Sequence[int],
    rounds: int = 7,
    budget_s: float = 3.0,
    gap_s: float = 0.0,
) -> ThreadChoice:
    """Run ``detect`` (one detection) with each thread count in turn, in the calling thread
    (the inference thread: OpenMP's count is per thread), ``gap_s`` idle seconds before each
    timed run, and keep the fewest threads within 5 % of the fastest median. A small network
    gains nothing from a second OpenMP thread at batch 1 and pays for waking it on every layer
    (demo model, 2 cores, idle threads sleeping: 11.1 against 16.8 ms a detection), and a free
    core decodes the next requests meanwhile. At least 3 rounds, then rounds until
    ``budget_s`` is spent (a slow network calibrates in a few seconds at start-up). Leaves
    torch set to the choice."""
    import statistics

    import torch

    counts = sorted(set(int(c) for c in candidates))
    times: dict[int, list[float]] = {c: [] for c in counts}
    started = time.perf_counter()
    for round_ in range(rounds + 1):  # round 0 warms each count up
        for count in counts:
            torch.set_num_threads(count)
            if gap_s > 0:
                time.sleep(gap_s)
            start = time.perf_counter()
            detect()
            if round_:
                times[count].append(1000.0 * (time.perf_counter() - start))
        if round_ >= 3 and time.perf_counter() - started > budget_s:
            break
    medians = {c: statistics.median(t) for c, t in times.items()}
    fastest = min(medians.values())
    threads = min(c for c in counts if medians[c] <= 1.05 * fastest)
    torch.set_num_threads(threads)
    return ThreadChoice(threads, medians)


@dataclass(frozen=True)
class LaneChoice:
    """Batches run at once (``lanes``) and each one's torch threads, and the images per second
    each measured layout gave (keys ``"LANESxTHREADS"``)."""

    lanes: int
    threads: int
    images_per_s: dict[str, float]


def choose_lanes(
    detect: Callable[[], object], batch: int, cores: int, threads: int, budget_s: float = 3.0
) -> LaneChoice:
    """Images per second of ``detect`` (a detection of ``batch`` images) in two layouts,
    alternately, at least 3 rounds, then rounds until ``budget_s`` is spent: one lane with
    ``threads`` torch threads, and ``cores`` lanes with one thread each, each running a batch
    at the same time (this thread and ``cores - 1`` helpers). Keeps the lanes when they are at
    least 5 % faster: with one thread a lane no OpenMP thread waits for another at every
    layer (demo model, 2 AMD cores, idle OpenMP threads sleeping: 150-169 against 105-134
    images/s, README "The grasp service"). Call it in the first lane's thread; leaves torch
    there at ``threads``."""
    import statistics

    import torch

    helpers = [inference_executor(1) for _ in range(cores - 1)]
    layouts = {f"1x{threads}": (1, threads), f"{cores}x1": (cores, 1)}  # key: (lanes, threads)
    rates: dict[str, list[float]] = {key: [] for key in layouts}
    started = time.perf_counter()
    try:
        for round_ in range(8):  # round 0 warms each layout up
            for key, (lanes, each) in layouts.items():
                torch.set_num_threads(each)
                start = time.perf_counter()
                others = [h.submit(detect) for h in helpers[: lanes - 1]]
                detect()
                for other in others:
                    other.result()
                if round_:
                    rates[key].append(lanes * batch / (time.perf_counter() - start))
            if round_ >= 3 and time.perf_counter() - started > budget_s:
                break
    finally:
        for helper in helpers:
            helper.shutdown(wait=True)
    medians = {key: statistics.median(r) for key, r in rates.items()}
    parallel = cores > 1 and medians[f"{cores}x1"] >= 1.05 * medians[f"1x{threads}"]
    torch.set_num_threads(threads)
    return LaneChoice(cores if parallel else 1, 1 if parallel else threads, medians)


def inference_executor(threads: int | None = None, lane: int = 0) -> ThreadPoolExecutor:
    """The thread that runs the network: the first lane's is named ``sgdn-inference``, the
    others' ``sgdn-inference-LANE``. Load the model in the first one: PyTorch work in a second thread with several torch
    threads gives OpenMP a second team of threads, and the network then ran slower (demo model,
    2 cores: 11.5 against 9.1 ms a detection, README "The grasp service"); lanes side by side
    run with one torch thread each (:func:`choose_lanes`)."""
    name = "sgdn-inference" + (f"-{lane}" if lane else "")
    return ThreadPoolExecutor(
        1, thread_name_prefix=name, initializer=_set_threads, initargs=(threads,)
    )


class MicroBatcher:
    """``await batcher.submit(request) -> Answer``; :meth:`start` and :meth:`stop` in the app's
    lifespan. ``detect`` runs a list of requests (one network pass) and returns their
    detections in order, in ``executor`` (default: a new :func:`inference_executor`), which
    :meth:`stop` shuts down. ``lone_threads`` (when given, with ``threads``): the torch threads
    a batch of one runs with, ``threads`` those of larger batches (set in the inference thread
    before a batch when they differ from the last one's). ``lanes``: batches that may run at
    once, each in an inference thread of its own (``executor`` is the first; the model is
    shared, read only): while one lane's batch runs, the next batch forms and runs in another
    (on CPU with one torch thread a lane, no OpenMP thread waits on another:
    :func:`choose_lanes`)."""

    def __init__(
        self,
        detect: Callable[[Sequence[DetectRequest]], list[Detection]],
        max_batch: int = 8,
        max_wait_ms: float = 5.0,
        threads: int | None = None,
        executor: ThreadPoolExecutor | None = None,
        lone_threads: int | None = None,
        lanes: int = 1,
    ) -> None:
        if (
            max_batch < 1
            or lanes < 1
            or not max_wait_ms >= 0
            or any(t is not None and t < 1 for t in (threads, lone_threads))
            or (lone_threads is not None and threads is None)
        ):
            raise ValueError(
                f"need max_batch >= 1, lanes >= 1, max_wait_ms >= 0, threads >= 1 and "
                f"lone_threads >= 1 (with threads), got {max_batch}, {lanes}, {max_wait_ms}, "
                f"{threads}, {lone_threads}"
            )
        self.detect = detect
        self.max_batch = int(max_batch)
        self.max_wait = float(max_wait_ms) / 1000.0
        self._queue: asyncio.Queue[_Pending] | None = None
        self._worker: asyncio.Task | None = None
        self._executors = [executor or inference_executor(threads)]
        self._executors += [inference_executor(threads, lane) for lane in range(1, int(lanes))]
        self._free: asyncio.LifoQueue[int] | None = None  # lanes without a batch
        self._running: set[asyncio.Task] = set()  # batches in their lanes
        self._batch_threads = threads
        self._lone_threads = threads if lone_threads is None else lone_threads
        self._set_to: dict[int, int | None] = {}  # what each lane's thread was last set to
        self.batches = 0  # counters for /v1/model and the load benchmark
        self.requests = 0
        self.abandoned = 0  # requests whose client left before its answer (set by the app)
        self._arriving = 0  # requests being read and decoded (event-loop thread only)

    @contextlib.contextmanager
    def arrival(self) -> Iterator[None]:
        """Around reading and decoding a request before :meth:`submit`: a batch being formed
        waits up to ``max_wait_ms`` for requests on their way, and only for those."""
        self._arriving += 1
        try:
            yield
        finally:
            self._arriving -= 1

    @property
    def lanes(self) -> int:
        return len(self._executors)

    async def start(self) -> None:
        self._queue = asyncio.Queue()
        # the lane freed last runs the next batch: a lone request finds its thread's caches warm
        self._free = asyncio.LifoQueue()
        for lane in reversed(range(self.lanes)):  # the first lane (the model's loader) first
            self._free.put_nowait(lane)
        self._worker = asyncio.create_task(self._run(), name="sgdn-batcher")

    async def stop(self) -> None:
        """Stop after the requests already queued are answered."""
        if self._queue is not None:
            await self._queue.join()
        if self._worker is not None:
            self._worker.cancel()
            await asyncio.gather(self._worker, *self._running, return_exceptions=True)
        for executor in self._executors:
            executor.shutdown(wait=True)

    async def submit(self, request: DetectRequest) -> Answer:
        if self._queue is None:
            raise RuntimeError("the batcher is not running (start it in the app's lifespan)")
        future = asyncio.get_running_loop().create_future()
        await self._queue.put(_Pending(request, future))
        return await future

    async def _run(self) -> None:
        """Wait for a free lane, then form a batch and start it there (not waiting for it)."""
        while True:
            lane = await self._free.get()
            batch = await self._collect()
            live = [p for p in batch if not p.future.done()]  # clients still waiting
            for _ in range(len(batch) - len(live)):
                self._queue.task_done()
            if not live:
                self._free.put_nowait(lane)
                continue
            task = asyncio.create_task(self._run_batch(lane, live))
            self._running.add(task)
            task.add_done_callback(self._running.discard)

    async def _run_batch(self, lane: int, live: list[_Pending]) -> None:
        """One batch in ``lane``'s thread; answers each request's future, frees the lane."""
        loop = asyncio.get_running_loop()
        started = time.perf_counter()
        try:
            outcomes, batch_ms = await loop.run_in_executor(
                self._executors[lane], self._detect_isolated, lane, live
            )
        except Exception as error:  # the lane's thread itself failed (its pool shut down)
            outcomes, batch_ms = [error] * len(live), 0.0
        finally:
            self._free.put_nowait(lane)
        self.batches += 1
        self.requests += len(live)
        for pending, outcome in zip(live, outcomes, strict=True):
            if not pending.future.done():  # its client may have gone meanwhile
                if isinstance(outcome, BaseException):
                    pending.future.set_exception(outcome)
                else:
                    queue_ms = 1000.0 * (started - pending.queued)
                    pending.future.set_result(Answer(outcome, queue_ms, batch_ms, len(live)))
            self._queue.task_done()

    async def _collect(self) -> list[_Pending]:
        """The first waiting request, those queued behind it, and those on their way that come
        within ``max_wait`` of it."""
        batch = [await self._queue.get()]
        deadline = time.perf_counter() + self.max_wait
        while len(batch) < self.max_batch:
            try:
                batch.append(self._queue.get_nowait())
                continue
            except asyncio.QueueEmpty:
                pass
            if self._arriving == 0:
                break  # nothing on its way: run now
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                break
            try:
                batch.append(await asyncio.wait_for(self._queue.get(), remaining))
            except TimeoutError:
                break
        return batch

    def _use_threads(self, lane: int, size: int) -> None:
        """In ``lane``'s thread: the torch threads of a batch of ``size`` requests."""
        if self._lone_threads == self._batch_threads:
            return  # one count for every batch (the executor's)
        wanted = self._lone_threads if size == 1 else self._batch_threads
        if wanted != self._set_to.get(lane):
            _set_threads(wanted)
            self._set_to[lane] = wanted

    def _detect_isolated(
        self, lane: int, batch: list[_Pending]
    ) -> tuple[list[Detection | BaseException], float]:
        """In ``lane``'s thread: the batch's detections and the milliseconds these took; when the
        batch fails, each request alone, so that only a request that fails by itself gets an
        error (a 500 for its client)."""
        start = time.perf_counter()
        self._use_threads(lane, len(batch))
        outcomes = self._detect_each([pending.request for pending in batch])
        return outcomes, 1000.0 * (time.perf_counter() - start)

    def _detect_each(self, requests: list[DetectRequest]) -> list[Detection | BaseException]:
        try:
            return self.detect(requests)
        except Exception as error:
            if len(requests) == 1:
                return [error]
        outcomes: list[Detection | BaseException] = []
        for request in requests:
            try:
                outcomes.extend(self.detect([request]))
            except Exception as error:
                outcomes.append(error)
        return outcomes
