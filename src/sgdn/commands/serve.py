"""``sgdn serve``: the grasp service for robots over HTTP (:mod:`sgdn.serve`)."""

from __future__ import annotations

import argparse

from sgdn.commands._options import (
    add_detect_arguments,
    add_model_arguments,
    checkpoint_path,
    detect_overrides,
)

NAME = "serve"
HELP = "Serve grasp detection over HTTP: POST /v1/detect, GET /v1/model, /healthz, /docs."
# Idle OpenMP threads sleep instead of spinning, unless the environment says otherwise: between
# network passes the service decodes requests on the same cores, and spinning threads took them
# (demo model, 2 cores: 92 against 65 requests/s at concurrency 32; README "The grasp service")
ENVIRONMENT = {"OMP_WAIT_POLICY": "PASSIVE"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_model_arguments(parser)
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on (127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="port (8000)")
    parser.add_argument("--device", default="cpu", help="cpu, cuda, cuda:1 or auto (cpu)")
    parser.add_argument("--max-batch", type=int, default=8, help="requests per network pass (8)")
    parser.add_argument(
        "--max-wait-ms", type=float, default=5.0,
        help="how long a request waits for others to batch with (5 ms)",
    )  # fmt: skip
    parser.add_argument("--workers", type=int, default=1, help="processes, one model each (1)")
    parser.add_argument(
        "--threads", type=int, default=None,
        help="torch CPU threads for inference (default: measured at start-up, 1 or one per "
        "core, whichever detects faster, for batches at --max-batch and for a lone request "
        "after idle; /v1/model shows the choices)",
    )  # fmt: skip
    parser.add_argument(
        "--lanes", type=int, default=None,
        help="batches run at once, each in an inference thread of its own sharing the model "
        "(default: 1, or on CPU one a core with one torch thread each when that detected "
        "faster at start-up; /v1/model shows the choice)",
    )  # fmt: skip
    add_detect_arguments(parser)
    parser.add_argument(
        "--max-body-mb", type=float, default=20.0, help="largest request body in MB (20)"
    )
    parser.add_argument(
        "--compile", action="store_true",
        help="torch.compile the network before serving (minutes at start, faster after)",
    )  # fmt: skip
    parser.add_argument(
        "--http", choices=("auto", "httptools", "h11"), default="auto",
        help="uvicorn's HTTP parser (auto: httptools when installed, else h11)",
    )  # fmt: skip
    parser.add_argument(
        "--loop", choices=("auto", "uvloop", "asyncio"), default="auto",
        help="uvicorn's event loop (auto: uvloop when installed, else asyncio)",
    )  # fmt: skip


def run(args: argparse.Namespace) -> int:
    from sgdn.serve.app import ServeSettings
    from sgdn.serve.server import ServerSettings, serve

    service = ServeSettings(
        args.max_batch, args.max_wait_ms, args.max_body_mb, args.threads, lanes=args.lanes
    )
    settings = ServerSettings(
        checkpoint=checkpoint_path(args), host=args.host, port=args.port, device=args.device,
        workers=args.workers, compile=args.compile, service=service, http=args.http,
        loop=args.loop, detect=detect_overrides(args),
    )  # fmt: skip
    serve(settings)
    return 0
