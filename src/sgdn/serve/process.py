"""``sgdn serve`` as a child process on a free port: what tests, benchmarks and scripts that
talk to a real service start it with."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from sgdn.extras import require


def free_port() -> int:
    """A TCP port nothing listens on now (the OS picks it)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def launch(*arguments: str, quiet: bool = False) -> tuple[subprocess.Popen, str]:
    """``sgdn ARGUMENTS --port P`` started on a free port (not waited for): the process and
    its URL. ``sgdn serve`` and ``sgdn label`` both take ``--port``."""
    port = free_port()
    command = [sys.executable, "-m", "sgdn", *arguments, "--port", str(port)]
    output = subprocess.DEVNULL if quiet else subprocess.PIPE
    process = subprocess.Popen(command, stdout=output, stderr=subprocess.STDOUT)
    return process, f"http://127.0.0.1:{port}"


def wait_until_up(
    process: subprocess.Popen, url: str, timeout: float = 120.0
) -> tuple[subprocess.Popen, str]:
    """Wait until ``url/healthz`` answers; ``RuntimeError`` with the server's output when it
    exits first or does not come up within ``timeout`` seconds."""
    httpx = require("serve", "httpx")

    deadline = time.time() + timeout
    while time.time() < deadline:
        if process.poll() is not None:
            said = process.stdout.read().decode() if process.stdout else ""
            raise RuntimeError(f"{process.args[3:]} exited with {process.returncode}: {said}")
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return process, url
        except httpx.HTTPError:
            time.sleep(0.2)
    process.kill()
    raise RuntimeError(f"{process.args[3:]} did not answer /healthz within {timeout:g} s")


def start_server(
    checkpoint: str | Path, *flags: str, timeout: float = 120.0, quiet: bool = False
) -> tuple[subprocess.Popen, str]:
    """Start ``sgdn serve --checkpoint CKPT FLAGS`` and wait until it answers (see
    :func:`wait_until_up`); the process and the service's URL."""
    launched = launch("serve", "--checkpoint", str(checkpoint), *flags, quiet=quiet)
    return wait_until_up(*launched, timeout=timeout)


def stop_server(process: subprocess.Popen, timeout: float = 60.0) -> int:
    """SIGTERM (requests in flight finish), then kill after ``timeout``; the exit status."""
    process.send_signal(signal.SIGTERM)
    try:
        return process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        return process.wait()
