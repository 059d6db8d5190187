"""Measurements as data: the one writer of ``results/*.json``, which benchmarks call.

A results file is ``{"records": [record, ...]}``; a record is one measurement with the keys of
:data:`REQUIRED_KEYS` (``note`` optional). ``scripts/render_results.py`` turns the files into
the tables of ``docs/results*.md``, so a number has one source, with its command, machine and
date.

A benchmark run as ``python benchmarks/NAME.py`` has this folder on its path:

>>> from _results import add_record  # doctest: +SKIP
>>> add_record("results/speed.json", {"id": "lat-demo-bf16-e2e", ...})  # doctest: +SKIP
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from sgdn.io import atomic_write_text

REQUIRED_KEYS = (
    "id",  # unique over all results files: a record is replaced by its id
    "topic",  # the table it belongs to in docs/results*.md
    "model",
    "data",  # a public dataset and its subset, never a local folder
    "protocol",  # what makes the number comparable: split, metric settings, top-k, ...
    "metric",
    "correct",  # int or None: with total, the renderer adds the Wilson 95 % interval
    "total",
    "value",
    "unit",
    "command",  # the command that produced it
    "machine",
    "date",  # YYYY-MM-DD
)
OPTIONAL_KEYS = ("note",)


def check_record(record: dict[str, Any]) -> None:
    """Raise ValueError naming what is wrong with ``record`` (missing or unknown keys, a count
    that is not an int, correct above total, a date not in YYYY-MM-DD form)."""
    missing = [key for key in REQUIRED_KEYS if key not in record]
    unknown = sorted(set(record) - set(REQUIRED_KEYS) - set(OPTIONAL_KEYS))
    if missing or unknown:
        raise ValueError(
            f"record {record.get('id')!r}: missing keys {missing}, unknown keys {unknown}; "
            f"a record has {', '.join(REQUIRED_KEYS)} and optionally note"
        )
    correct, total = record["correct"], record["total"]
    for name, count in (("correct", correct), ("total", total)):
        if count is not None and (isinstance(count, bool) or not isinstance(count, int)):
            raise ValueError(f"record {record['id']!r}: {name} must be an int or null")
    if (correct is None) != (total is None) or (total is not None and not 0 <= correct <= total):
        raise ValueError(
            f"record {record['id']!r}: correct and total go together, 0 <= correct <= total"
        )
    date = str(record["date"])
    if len(date) != 10 or date[4] != "-" or date[7] != "-" or not date.replace("-", "").isdigit():
        raise ValueError(f"record {record['id']!r}: date must be YYYY-MM-DD, got {date!r}")


def read_records(path: str | Path) -> list[dict[str, Any]]:
    """The records of one results file; ``[]`` for a file that does not exist yet."""
    path = Path(path)
    if not path.exists():
        return []
    return json.loads(path.read_text())["records"]


def add_record(path: str | Path, record: dict[str, Any]) -> None:
    """Add ``record`` to the results file ``path``, replacing the record with the same id (in
    its place), and write the file atomically (:func:`sgdn.io.atomic_write_text`: a temporary file, then
    ``os.replace``)."""
    check_record(record)
    path = Path(path)
    records = read_records(path)
    ids = [existing["id"] for existing in records]
    if record["id"] in ids:
        records[ids.index(record["id"])] = record
    else:
        records.append(record)
    atomic_write_text(path, json.dumps({"records": records}, indent=1, ensure_ascii=False) + "\n")
