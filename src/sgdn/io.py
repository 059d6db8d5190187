"""Atomic file output: a crash never leaves a half-written file behind.

Every writer goes to a temporary file ``.<name>.<random>.tmp`` in the destination folder,
flushes it to disk and then renames it over the destination (``os.replace`` is atomic on POSIX
and Windows). Files get the usual permissions (``0666`` minus the umask), not the temporary
file's ``0600``. A process killed mid-write leaves only such a temporary file, which
:func:`remove_stale_temporaries` clears.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any


def atomic_write(path: str | Path, write: Callable[[IO[bytes]], Any]) -> Path:
    """Call ``write(file)`` on a temporary binary file, then rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            write(handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)
    except BaseException as error:
        Path(tmp).unlink(missing_ok=True)
        cause = _os_error_behind(error)
        if cause is None:
            raise
        raise OSError(cause.errno, cause.strerror or str(cause), str(path)) from None
    return path


def _os_error_behind(error: BaseException) -> OSError | None:
    """The ``OSError`` (a full disk, say) behind a writer's failure, when the writer reported it
    as another error (``torch.save`` raises ``RuntimeError`` from inside its C++ writer)."""
    seen: BaseException | None = error
    for _ in range(8):
        if seen is None or isinstance(seen, KeyboardInterrupt | SystemExit):
            return None
        if isinstance(seen, OSError) and seen.errno is not None:
            return seen
        seen = seen.__cause__ or seen.__context__
    return None


def current_umask() -> int:
    """The process's umask (reading it means setting it: put back at once)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def remove_stale_temporaries(folder: str | Path) -> list[Path]:
    """Delete the temporary files an interrupted :func:`atomic_write` left in ``folder``."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    stale = [p for p in folder.glob(".*.tmp") if p.is_file()]
    for path in stale:
        path.unlink(missing_ok=True)
    return stale


def new_partial_folder(out: str | Path, log: Callable[[str], Any] | None = None) -> Path:
    """A new hidden folder ``.<name>.partial-<pid>-*`` beside ``out``, to build ``out`` in and
    rename at the end; the ones of earlier writes whose process is gone (``kill -9``, a crash)
    are deleted first, each named to ``log`` (default: a line on stderr)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for stale in sorted(out.parent.glob(f".{out.name}.partial-*")):
        pid = stale.name.removeprefix(f".{out.name}.partial-").split("-")[0]
        if stale.is_dir() and not (pid.isdigit() and _process_alive(int(pid))):
            shutil.rmtree(stale, ignore_errors=True)
            (log or _note)(f"removed {stale}, left by an interrupted write of {out}")
    return Path(tempfile.mkdtemp(prefix=f".{out.name}.partial-{os.getpid()}-", dir=out.parent))


@contextlib.contextmanager
def partial_folder(out: str | Path) -> Iterator[Path]:
    """:func:`new_partial_folder` for the files that make ``out``, deleted on leaving (move the
    finished file out of it with ``os.replace``: the same filesystem, so atomic)."""
    folder = new_partial_folder(out)
    try:
        yield folder
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def _note(line: str) -> None:
    print(f"note: {line}", file=sys.stderr)


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # another user's process
    return pid > 0


def check_writable(path: str | Path) -> Path:
    """Raise a clear error now, before any work, if ``path`` cannot be written later.

    Creates the missing parent folders; refuses a path that is a folder or lies under a file,
    and a folder where a file cannot be made (tried: a temporary file, deleted at once).
    """
    path = Path(path)
    if path.is_dir():
        raise IsADirectoryError(f"{path} is a folder; give a file name to write")
    parent = path.parent
    for ancestor in [parent, *parent.parents]:
        if ancestor.exists():
            if not ancestor.is_dir():
                raise NotADirectoryError(f"cannot write {path}: {ancestor} is a file, not a folder")
            break
    try:
        parent.mkdir(parents=True, exist_ok=True)
        if not os.access(parent, os.W_OK):
            raise PermissionError
        fd, probe = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=parent)
        os.close(fd)  # a file really made: os.access says yes to root on a read-only mount
        try:
            os.chmod(probe, 0o666 & ~current_umask())  # as atomic_write will (EPERM on some)
        finally:
            os.unlink(probe)
    except OSError as error:
        why = error.strerror or "not writable"
        raise PermissionError(
            f"cannot write {path}: {why} in the folder {parent}; write somewhere else"
        ) from None
    return path


def check_writable_folder(path: str | Path) -> Path:
    """:func:`check_writable` for an output folder: made now when missing; refused when it is a
    file or no file can be made in it."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{path} is a file; give a folder to write into")
    check_writable(path / "output")
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return atomic_write(path, lambda f: f.write(text.encode("utf-8")))


def atomic_write_json(path: str | Path, data: Any) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    return atomic_write_text(path, json.dumps(data, indent=2, sort_keys=False) + "\n")


def atomic_torch_save(path: str | Path, obj: Any) -> Path:
    """``torch.save(obj)`` to ``path`` atomically (checkpoints)."""
    import torch

    return atomic_write(path, lambda f: torch.save(obj, f))


def read_text_file(path: str | Path, what: str = "text") -> str:
    """The UTF-8 text of ``path``; a clear error naming the file when it is not text."""
    path = Path(path)
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(
            f"{path}: not a {what} file (byte {error.object[error.start]:#04x} at offset "
            f"{error.start} is not UTF-8 text)"
        ) from None


def sha256_of(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, as hex (read in 1 MB blocks)."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_number_lines(
    path: str | Path, num_fields: int, expected: str, sep: str | None = None
) -> list[tuple[int, list[float]]]:
    """``(line number, values)`` of every non-blank line of a text file of numbers.

    Each line must hold exactly ``num_fields`` numbers separated by ``sep`` (whitespace when
    None; surrounding whitespace and CRLF endings are ignored). Anything else raises
    ``ValueError("PATH:LINE: expected EXPECTED, got 'the line'")``. ``NaN`` parses as a number:
    callers decide what a non-finite value means.
    """
    path = Path(path)
    records = []
    for line_no, line in enumerate(read_text_file(path).splitlines(), start=1):
        text = line.strip()
        if not text:
            continue
        fields = text.split(sep)
        try:
            if len(fields) != num_fields:
                raise ValueError
            records.append((line_no, [float(v) for v in fields]))
        except ValueError:
            raise ValueError(f"{path}:{line_no}: expected {expected}, got {text!r}") from None
    return records


MAX_JSON_DEPTH = 200
"""How deep JSON that sgdn reads may nest (prediction files, label documents, request bodies):
far deeper than any of its formats, far shallower than what exhausts the parser's recursion."""
_JSON_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"?')


def loads_json(text: str | bytes, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """``json.loads(text)`` after checking, without recursion, that it nests at most
    ``max_depth`` arrays / objects deep; raises ``ValueError`` (``json.JSONDecodeError``,
    ``UnicodeDecodeError`` or one naming the limit), never ``RecursionError``."""
    import numpy as np

    if isinstance(text, bytes | bytearray):
        text = bytes(text).decode("utf-8")
    brackets = _JSON_STRING.sub("", text).encode("utf-8", "surrogatepass")
    codes = np.frombuffer(brackets, np.uint8)
    steps = np.isin(codes, (ord("["), ord("{"))).astype(np.int64)
    steps -= np.isin(codes, (ord("]"), ord("}")))
    if steps.size and int(np.cumsum(steps).max()) > max_depth:
        raise ValueError(f"JSON nested deeper than {max_depth} levels (the limit)")
    return json.loads(text)
