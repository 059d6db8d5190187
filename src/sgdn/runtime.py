"""Where and how the network runs: the device, the precision and the process group.

Shared by training (:mod:`sgdn.train`) and inference (:mod:`sgdn.detect`):

* :func:`resolve_device`: ``"auto"`` means CUDA when available (the local rank's GPU under
  ``torchrun``), else the CPU; asking for CUDA without one is a clear error;
* :func:`resolve_dtype`: the inference precision, ``"auto"`` being bf16 where the hardware
  computes it natively (a GPU that supports it; a CPU with AMX or AVX-512 BF16, read from the
  CPU's own flags by :func:`cpu_capabilities`) and fp32 elsewhere;
* :func:`autocast`: mixed precision for a dtype (``None`` = float32, no autocast);
* :func:`synchronize`: wait for queued device work, so timings measure the work;
* :class:`Runtime` and :func:`make_runtime`: one training process's device, precision and rank;
  :func:`all_reduce_mean` and :func:`any_rank` keep every rank on the same branch.
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass

import torch
import torch.distributed as dist

from sgdn.config import DTYPES, TrainConfig

PRECISIONS: dict[str, torch.dtype | None] = {
    "fp32": None,
    "bf16": torch.bfloat16,
    "fp16": torch.float16,
}
"""Inference precisions of a PyTorch model by name; ``None`` runs float32 without autocast."""
BF16_FLAGS = ("amx_bf16", "avx512_bf16")  # CPU flags of native bf16 arithmetic
INT8_FLAGS = ("amx_int8", "avx512_vnni", "avx_vnni")  # CPU flags of fast int8 dot products


def cpu_capabilities() -> dict:
    """The CPU's name, its bf16 / int8 / AVX-512 flags (Linux ``/proc/cpuinfo``) and what
    PyTorch dispatches to; what speed reports print beside their numbers."""
    import platform

    name, flags = platform.processor() or platform.machine(), set()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name") and name in ("", platform.machine()):
                    name = line.split(":", 1)[1].strip()
                elif line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    break
    except OSError:  # not Linux: no flags, so no native bf16 claimed
        pass
    wanted = (*BF16_FLAGS, *INT8_FLAGS, "avx512f", "avx2")
    return {
        "name": name,
        "flags": sorted(f for f in wanted if f in flags),
        "torch_capability": torch.backends.cpu.get_cpu_capability(),
        "native_bf16": any(f in flags for f in BF16_FLAGS),
        "native_int8": any(f in flags for f in INT8_FLAGS),
    }


def resolve_dtype(name: str, device: torch.device) -> str:
    """The precision ``name`` stands for on ``device`` (``"auto"``: bf16 where native, else
    fp32); an unknown name is an error listing :data:`DTYPES`."""
    if name not in DTYPES:
        raise ValueError(f"dtype must be one of {list(DTYPES)}, got {name!r}")
    if name != "auto":
        return name
    if device.type == "cuda":
        return "bf16" if torch.cuda.is_bf16_supported() else "fp32"
    return "bf16" if cpu_capabilities()["native_bf16"] else "fp32"


DEVICE_NAMES = ("auto", "cpu", "cuda", "cuda:N", "mps")
"""The device names sgdn takes (``--device``, ``train.device``)."""


def check_device_name(name: object) -> str:
    """``name`` when it is one of :data:`DEVICE_NAMES` (``cuda:N`` with a number), else a
    ``ValueError`` listing them; checks the spelling only, not that the device is there."""
    text = str(name).strip().lower() if isinstance(name, str) else ""
    kind, colon, index = text.partition(":")
    if kind in ("auto", "cpu", "cuda", "mps") and (not colon or kind == "cuda" and index.isdigit()):
        return text
    raise ValueError(f"device must be one of {', '.join(DEVICE_NAMES)}, got {name!r}")


def resolve_device(name: str = "auto") -> torch.device:
    """``"auto"``: CUDA when available (the local rank's GPU under torchrun), else CPU; a name
    not in :data:`DEVICE_NAMES` is a ``ValueError`` listing them."""
    name = check_device_name(name)
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    device = torch.device(name)
    if device.type == "mps" and not torch.backends.mps.is_available():
        raise ValueError("device 'mps' was asked for but no Apple GPU (MPS) is available")
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {name!r} was asked for but no CUDA device is available")
        if device.index is None:
            device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", 0)))
    return device


def autocast(device: torch.device, dtype: torch.dtype | None):
    """``torch.autocast`` on ``device`` for ``dtype``; a no-op context for ``None`` (float32)."""
    if dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=dtype)


def synchronize(device: torch.device) -> None:
    """Wait for the device's queued work (CUDA); nothing to wait for on the CPU."""
    if device.type == "cuda":
        torch.cuda.synchronize(device)


@dataclass
class Runtime:
    """Where and how this training process runs."""

    device: torch.device
    amp_dtype: torch.dtype | None  # bf16 autocast on GPU, None = float32
    channels_last: bool
    rank: int = 0
    world_size: int = 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    def autocast(self):
        """Mixed precision of this process (a no-op context in float32)."""
        return autocast(self.device, self.amp_dtype)

    @property
    def precision(self) -> str:
        return "bf16" if self.amp_dtype is torch.bfloat16 else "float32"


def make_runtime(train: TrainConfig) -> Runtime:
    """Device, precision and process group of this process (``torchrun`` sets WORLD_SIZE).

    Under ``torchrun`` the process group is NCCL on GPU and gloo on CPU. bf16 autocast runs on
    a GPU that supports it (``train.amp`` ``"auto"`` or ``"bf16"``); the CPU trains in float32.
    ``train.num_threads`` sets torch's intra-op threads for the process.
    """
    try:
        device = resolve_device(train.device)
    except ValueError as error:
        raise ValueError(f"train.device: {error}") from None
    if train.num_threads is not None:
        torch.set_num_threads(train.num_threads)
    amp_dtype = None
    if device.type == "cuda" and train.amp in ("auto", "bf16"):
        if torch.cuda.is_bf16_supported():
            amp_dtype = torch.bfloat16
        elif train.amp == "bf16":
            raise ValueError("train.amp=bf16 but this GPU does not support bfloat16")
    world_size = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if world_size > 1 and not dist.is_initialized():
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    channels_last = train.channels_last and device.type == "cuda"
    return Runtime(device, amp_dtype, channels_last, rank, world_size)


def all_reduce_mean(values: torch.Tensor, runtime: Runtime) -> torch.Tensor:
    """The mean of ``values`` over all ranks (the values themselves in one process)."""
    if runtime.distributed:
        values = values.clone()
        dist.all_reduce(values)
        values /= runtime.world_size
    return values


def max_over_ranks(value: float, runtime: Runtime) -> float:
    """The largest of every rank's ``value`` (the value itself in one process)."""
    if not runtime.distributed:
        return float(value)
    tensor = torch.tensor([float(value)], dtype=torch.float64, device=runtime.device)
    dist.all_reduce(tensor, op=dist.ReduceOp.MAX)
    return float(tensor.item())


def any_rank(flag: bool, runtime: Runtime) -> bool:
    """True when ``flag`` is true on any rank (so every rank takes the same branch)."""
    return max_over_ranks(float(flag), runtime) > 0
