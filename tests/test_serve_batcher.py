"""The service's batcher without a server: a lone request runs at once, batches form from
requests on their way, lanes run batches side by side, the inference threads and lanes are
measured, and a request whose client left is dropped before the network."""

from __future__ import annotations

import contextlib
import threading
import time
from concurrent.futures import ThreadPoolExecutor

import pytest


def test_batcher_runs_a_lone_request_at_once_and_waits_only_for_requests_on_their_way():
    import asyncio

    import torch

    from sgdn.serve.batcher import MicroBatcher

    sizes, threads = [], []

    def detect(requests):
        sizes.append(len(requests))
        threads.append(torch.get_num_threads())  # in the inference thread
        return [f"detection of {r}" for r in requests]

    async def scenario():
        batcher = MicroBatcher(detect, max_batch=8, max_wait_ms=60_000, threads=2, lone_threads=1)
        await batcher.start()
        # nothing else on its way: answered long before the 60 s max wait
        alone = await asyncio.wait_for(batcher.submit("a"), timeout=10)
        assert (alone.detection, alone.batch_size) == ("detection of a", 1)
        # a second request still being decoded: the first waits for it, one batch of two
        with batcher.arrival():
            first = asyncio.create_task(batcher.submit("b"))
            await asyncio.sleep(0.2)
            assert not first.done()
        second = await asyncio.wait_for(batcher.submit("c"), timeout=10)
        assert (await first).batch_size == second.batch_size == 2
        await batcher.stop()

    asyncio.run(scenario())
    assert sizes == [1, 2]
    assert threads == [1, 2]  # a lone request on its own thread count, a batch on the other
    with pytest.raises(ValueError, match="lone_threads >= 1"):
        MicroBatcher(detect, lone_threads=1)  # lone threads need the batches' count too


def test_batches_run_side_by_side_in_lanes_and_each_request_gets_its_own_answer():
    import asyncio

    from sgdn.serve.batcher import MicroBatcher

    running, both, names = [], threading.Barrier(2, timeout=10), set()  # names: threads

    def detect(requests):
        running.append(list(requests))
        names.add(threading.get_ident())
        if len(running) <= 2:  # the first two batches: each waits until the other runs too
            both.wait()
        if "bad" in requests:
            raise ValueError("a bad request")
        return [f"detection of {r}" for r in requests]

    async def scenario():
        batcher = MicroBatcher(detect, max_batch=2, max_wait_ms=0, lanes=2)
        assert batcher.lanes == 2
        await batcher.start()
        first = asyncio.create_task(batcher.submit("a"))
        await asyncio.sleep(0.1)  # "a" runs in one lane, alone
        rest = [asyncio.create_task(batcher.submit(r)) for r in ("b", "bad")]
        answers = await asyncio.wait_for(
            asyncio.gather(first, *rest, return_exceptions=True), timeout=20
        )
        await batcher.stop()
        return answers

    first, second, bad = asyncio.run(scenario())
    assert (first.detection, first.batch_size) == ("detection of a", 1)
    assert second.detection == "detection of b"
    assert isinstance(bad, ValueError)  # the failed batch retried a request at a time
    assert running[0] == ["a"] and "b" in running[1] and len(names) == 2
    with pytest.raises(ValueError, match="lanes >= 1"):
        MicroBatcher(detect, lanes=0)


@pytest.mark.parametrize(("serial", "lanes"), [(False, 2), (True, 1)])
def test_batches_run_side_by_side_when_that_detects_faster(serial, lanes):
    from sgdn.serve.batcher import choose_lanes

    lock = threading.Lock() if serial else contextlib.nullcontext()

    def detect():  # 20 ms a batch; side by side unless one lock serialises them
        with lock:
            time.sleep(0.02)

    choice = choose_lanes(detect, batch=4, cores=2, threads=2, budget_s=0.0)
    assert (choice.lanes, choice.threads) == (lanes, 1 if lanes > 1 else 2)
    assert choice.images_per_s["1x2"] == pytest.approx(200, rel=0.3)  # 4 images / 20 ms
    assert choice.images_per_s["2x1"] == pytest.approx(200 if serial else 400, rel=0.3)


@pytest.mark.parametrize(
    ("ms_by_threads", "chosen"),
    [({1: 2.0, 2: 15.0}, 1), ({1: 15.0, 2: 2.0}, 2), ({1: 20.0, 2: 20.0}, 1)],
)
def test_the_inference_threads_are_the_fewest_that_detect_about_fastest(ms_by_threads, chosen):
    import torch

    from sgdn.serve.batcher import choose_threads

    def detect():  # as slow as the thread count it runs with says
        time.sleep(ms_by_threads[torch.get_num_threads()] / 1000)

    def in_a_thread():  # the inference thread's own count, as in the service
        choice = choose_threads(detect, (2, 1), rounds=3, budget_s=0.0, gap_s=0.005)
        return choice, torch.get_num_threads()

    with ThreadPoolExecutor(1) as thread:
        choice, left_set = thread.submit(in_a_thread).result()
    assert choice.threads == left_set == chosen
    assert sorted(choice.measured_ms) == [1, 2]
    for count, ms in choice.measured_ms.items():
        assert ms == pytest.approx(ms_by_threads[count], abs=3.0)


def test_a_request_whose_client_left_is_dropped_before_the_network():
    import asyncio
    import threading

    from sgdn.serve.app import ClientGone, until_disconnected
    from sgdn.serve.batcher import MicroBatcher

    ran, release = [], threading.Event()

    def detect(requests):
        ran.extend(requests)
        release.wait(10)  # the network is busy with the first request
        return [f"detection of {r}" for r in requests]

    class Gone:  # an ASGI request whose client has closed the connection
        async def receive(self):
            return {"type": "http.disconnect"}

    async def scenario():
        batcher = MicroBatcher(detect, max_batch=8, max_wait_ms=0)
        await batcher.start()
        busy = asyncio.create_task(batcher.submit("a"))
        await asyncio.sleep(0.1)
        with pytest.raises(ClientGone):
            await until_disconnected(Gone(), batcher.submit("b"))
        release.set()
        assert (await busy).detection == "detection of a"
        await batcher.stop()

    asyncio.run(scenario())
    assert ran == ["a"]  # "b" was queued behind "a" and dropped unrun
