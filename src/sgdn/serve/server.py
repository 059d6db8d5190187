"""Running the service: one model per process, uvicorn in front (``sgdn serve``).

``workers > 1`` starts that many processes (uvicorn's own process manager), each loading the
model once; they share the port. SIGTERM / Ctrl-C stop accepting new connections and finish
the requests in flight (up to ``graceful_seconds``) before the process exits: with status 0
after SIGTERM, 130 after Ctrl-C. The address is checked before the model loads.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import threading
from dataclasses import asdict, dataclass, field, replace

from sgdn.extras import require
from sgdn.label.session import LabelSettings
from sgdn.runtime import check_device_name
from sgdn.serve.app import ServeSettings, create_app

ENVIRONMENT = "SGDN_SERVE"  # the worker processes' settings, as JSON


@dataclass(frozen=True)
class ServerSettings:
    """Where the model comes from and where the service listens."""

    checkpoint: str  # checkpoint of sgdn train / sgdn demo
    host: str = "127.0.0.1"
    port: int = 8000
    device: str = "cpu"
    workers: int = 1  # processes, each with its own copy of the model
    compile: bool = False  # torch.compile, then a warm-up call before the port opens
    # detection settings replacing the model's (sgdn.config.DetectConfig field names: dtype,
    # opening, candidates, tta, point_score, ...); empty: the model's detect section
    detect: dict = field(default_factory=dict)
    graceful_seconds: float = 30.0  # at shutdown, how long requests in flight may take
    http: str = "auto"  # uvicorn's HTTP parser: auto (httptools when installed), httptools, h11
    loop: str = "auto"  # uvicorn's event loop: auto (uvloop when installed), uvloop, asyncio
    service: ServeSettings = field(default_factory=ServeSettings)

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise ValueError(f"port must be in [0, 65535], got {self.port}")
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
        check_device_name(self.device)
        http, loop = ("auto", *PROTOCOLS["http"]), ("auto", *PROTOCOLS["loop"])
        if self.http not in http or self.loop not in loop:
            raise ValueError(
                f"http must be one of {http} and loop one of {loop}, got {self.http!r}, "
                f"{self.loop!r}"
            )
        for name, (compiled, _) in zip((self.http, self.loop), PROTOCOLS.values(), strict=True):
            if name == compiled and not _installed(compiled):
                raise ValueError(f"{name} is not installed: pip install 'sgdn[serve]'")


PROTOCOLS = {"http": ("httptools", "h11"), "loop": ("uvloop", "asyncio")}
"""uvicorn's choices: (compiled, pure Python); ``auto`` takes the compiled one when installed
(its module has the choice's name)."""


def _installed(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def protocols(settings: ServerSettings) -> dict[str, str]:
    """The HTTP parser and event loop uvicorn runs with, ``auto`` resolved as uvicorn resolves
    it: the compiled ones (httptools, uvloop; ``pip install 'sgdn[serve]'`` brings both on Linux
    and macOS) when installed. With them the demo model's median round trip at concurrency 1 was
    1.4-4.8 ms shorter on 2 cores (docs/results-service.md)."""
    chosen = {"http": settings.http, "loop": settings.loop}
    for key, (compiled, pure) in PROTOCOLS.items():
        if chosen[key] == "auto":
            chosen[key] = compiled if _installed(compiled) else pure
    return chosen


def build_app(settings: ServerSettings):
    """Load the model and make the application (the model loads before the port opens, in the
    thread that will run it, and answers one warm-up call there)."""
    from sgdn.serve.batcher import inference_executor

    executor = inference_executor(settings.service.threads)
    detector, lone, batches, lanes = executor.submit(load_detector, settings).result()
    service = settings.service
    facts = dict(protocols(settings))
    if lone is not None:
        batches = batches or lone
        service = replace(service, threads=batches.threads, lone_threads=lone.threads)
        facts["threads_measured_ms"] = {str(c): ms for c, ms in batches.measured_ms.items()}
        facts["lone_threads_measured_ms"] = {str(c): ms for c, ms in lone.measured_ms.items()}
    if lanes is not None:
        service = replace(service, lanes=lanes.lanes, threads=lanes.threads)
        if lanes.images_per_s:
            facts["lanes_measured_images_per_s"] = lanes.images_per_s
    return create_app(detector, service, executor=executor, facts=facts)


def load_detector(settings: ServerSettings):
    """The service's detector, warmed up at batch 1 (and at the largest batch when compiled:
    compile now, not on a client's first request), and, unless ``--threads`` says, the torch
    threads of its inference thread (:func:`sgdn.serve.batcher.choose_threads`): for a lone
    request measured at batch 1 after idle gaps (:data:`~sgdn.serve.batcher.LONE_GAP_S`), for
    batches at ``--max-batch`` back to back (None when ``--max-batch 1``); both None when not
    chosen: a GPU, ONNX Runtime, a given count or one core. Then, unless ``--lanes`` or
    ``--threads`` says, whether batches run one at a time or one a core at once
    (:func:`~sgdn.serve.batcher.choose_lanes`; None when not chosen). Run it in the inference
    thread."""
    import numpy as np
    import torch

    from sgdn.detect.detector import GraspDetector
    from sgdn.serve.batcher import LONE_GAP_S, LaneChoice, choose_lanes, choose_threads

    detector = GraspDetector.from_checkpoint(
        settings.checkpoint, device=settings.device, compile=settings.compile, **settings.detect
    )
    size = detector.input_size
    blank = np.zeros((size, size, 3), np.uint8)
    for batch in sorted({1, settings.service.max_batch} if settings.compile else {1}):
        detector.detect([blank] * batch)
    most = torch.get_num_threads()
    given = settings.service.threads is not None
    if given or detector.device.type != "cpu" or detector.backend != "torch" or most < 2:
        return detector, None, None, None
    counts, largest = (1, most), settings.service.max_batch
    batches = lanes = None
    if largest > 1:

        def full_batch() -> object:
            return detector.detect([blank] * largest)

        batches = choose_threads(full_batch, counts, budget_s=2.0)
        given_lanes = settings.service.lanes
        if given_lanes is None:
            lanes = choose_lanes(full_batch, largest, most, batches.threads)
        elif given_lanes > 1:  # the cores shared out among the lanes
            lanes = LaneChoice(given_lanes, max(1, most // given_lanes), {})
    lone = choose_threads(lambda: detector.detect(blank), counts, gap_s=LONE_GAP_S)
    return detector, lone, batches, lanes


def app_from_environment():
    """The application of a worker process (``workers > 1``), from :data:`ENVIRONMENT`."""
    limit_malloc_arenas()
    data = json.loads(os.environ[ENVIRONMENT])
    data["service"] = ServeSettings(**data["service"])
    return build_app(ServerSettings(**data))


def limit_malloc_arenas(arenas: int = 2) -> bool:
    """Cap glibc's malloc arenas (as ``MALLOC_ARENA_MAX`` would) unless the environment sets
    it: each request-decoding thread otherwise gets an arena of its own, and the resident memory
    of a busy server creeps up (+6.4 % against +3.1 % with 2 arenas over a 2-minute load test,
    docs/service.md). Returns whether it was set (False off glibc)."""
    import ctypes
    import ctypes.util

    if "MALLOC_ARENA_MAX" in os.environ:
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        return bool(libc.mallopt(-8, int(arenas)))  # -8: M_ARENA_MAX
    except (OSError, AttributeError):
        return False


def check_address(host: str, port: int) -> None:
    """Raise ``ValueError`` now, before the model loads, when the service could not listen on
    ``host:port``: an address that is no interface of this machine, or a port in use."""
    try:
        family, kind, proto, _, address = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)[0]
    except (socket.gaierror, UnicodeError) as error:
        raise ValueError(
            f"--host {host}: not an address to listen on ({error}); e.g. 127.0.0.1 or 0.0.0.0"
        ) from None
    with socket.socket(family, kind, proto) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn binds
        try:
            probe.bind(address)
        except OSError as error:
            raise ValueError(
                f"cannot listen on {host}:{port} ({error.strerror}); another server may hold "
                "the port: stop it or choose another with --port"
            ) from None


def _recording(handle_exit, signals: list[int]):
    """uvicorn's signal handler, also noting each signal in ``signals``."""

    def handle(signum, frame) -> None:
        signals.append(signum)
        handle_exit(signum, frame)

    return handle


@contextlib.contextmanager
def _sigterm_returns():
    """After uvicorn's graceful shutdown it raises the signal that stopped it again: SIGTERM
    then returns (exit 0) instead of killing the process; SIGINT stays ``KeyboardInterrupt``."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, lambda signum, frame: None)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_until_stopped(server) -> None:
    """Run one uvicorn ``server`` until SIGTERM (returns) or Ctrl-C (``KeyboardInterrupt``,
    the command's exit code 130), both after the requests in flight are answered."""
    signals: list[int] = []
    server.handle_exit = _recording(server.handle_exit, signals)
    with _sigterm_returns():
        try:
            server.run()
        except SystemExit:  # uvicorn's start-up failure (e.g. the port taken meanwhile)
            where = f"{server.config.host}:{server.config.port}"
            raise OSError(f"the service could not start on {where}") from None
    if signal.SIGINT in signals:  # shut down gracefully, then the exit code of Ctrl-C
        raise KeyboardInterrupt


def serve(settings: ServerSettings) -> None:
    """Run until SIGTERM / Ctrl-C (module docstring); Ctrl-C ends in ``KeyboardInterrupt``
    once the requests in flight are answered (the command's exit code 130); SIGTERM returns."""
    uvicorn = require("serve", "uvicorn")

    check_address(settings.host, settings.port)
    limit_malloc_arenas()
    options = {
        "host": settings.host, "port": settings.port, "log_level": "info",
        "timeout_graceful_shutdown": settings.graceful_seconds, **protocols(settings),
    }  # fmt: skip
    if settings.workers == 1:
        run_until_stopped(uvicorn.Server(uvicorn.Config(build_app(settings), **options)))
        return
    os.environ[ENVIRONMENT] = json.dumps(asdict(settings))
    uvicorn.run(
        "sgdn.serve.server:app_from_environment", factory=True, workers=settings.workers, **options
    )


def build_label_app(label: LabelSettings, service: ServeSettings | None = None):
    """The web app of a labelling session (``sgdn label``) and the session: with a checkpoint
    as ``label.assist`` the model also serves ``/v1/detect`` and the viewer."""
    from sgdn.label.session import LabelSession

    detector = None
    if label.assist not in (None, "geometric"):
        from sgdn.detect.detector import GraspDetector

        detector = GraspDetector.from_checkpoint(label.assist, device=label.device)
    session = LabelSession(label, detector)
    return create_app(detector, service or ServeSettings(), labelling=session), session


def serve_label(
    label: LabelSettings, host: str = "127.0.0.1", port: int = 8000, open_browser: bool = True
) -> None:
    """Run the labelling app until SIGTERM (returns) or Ctrl-C (``KeyboardInterrupt``, exit
    code 130); every change is already saved when it stops."""
    import webbrowser

    uvicorn = require("serve", "uvicorn")

    check_address(host, port)
    app, session = build_label_app(label)
    url = f"http://{host}:{port}/label"
    print(
        f"sgdn label: {len(session.entries)} images of {label.images}, labels into "
        f"{session.out}: open {url}",
        flush=True,
    )
    if open_browser:
        threading.Timer(1.5, webbrowser.open, [url]).start()
    run_until_stopped(
        uvicorn.Server(uvicorn.Config(app, host=host, port=port, log_level="warning"))
    )
