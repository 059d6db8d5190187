"""The documentation as a product: generated result tables match their data, every record is
complete, and the pages stay short and name public datasets, never a folder beside the repo."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from sgdn.sim.report import wilson_interval

ROOT = Path(__file__).resolve().parents[1]
SHARED = "../" + "shared"  # spelled in two parts so that this file does not name it itself


def _load(path: Path, name: str):
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


results = _load(ROOT / "benchmarks" / "_results.py", "sgdn_bench_results")


def _records() -> list[tuple[Path, dict]]:
    return [
        (path, record)
        for path in sorted((ROOT / "results").glob("*.json"))
        for record in json.loads(path.read_text())["records"]
    ]


def test_wilson_interval_matches_a_hand_computed_value():
    # 8 of 10, z = 1.96: centre (0.8 + 3.8416/20) / (1 + 3.8416/10) = 0.716738,
    # half 1.96 * sqrt(0.016 + 3.8416/400) / 1.38416 = 0.226581
    low, high = wilson_interval(8, 10)
    assert low == pytest.approx(0.490157, abs=1e-6)
    assert high == pytest.approx(0.943319, abs=1e-6)
    assert wilson_interval(0, 0) == (0.0, 1.0)


def test_rendered_results_pages_match_the_data():
    done = subprocess.run(
        [sys.executable, str(ROOT / "scripts" / "render_results.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr


def test_every_record_is_complete_and_ids_are_unique():
    records = _records()
    assert records, "results/*.json hold no records"
    ids = [record["id"] for _, record in records]
    assert len(ids) == len(set(ids)), "record ids repeat across results/*.json"
    for path, record in records:
        results.check_record(record)  # raises naming the record and what is wrong
        if record["correct"] is not None and record["unit"] == "%":
            rate = 100 * record["correct"] / record["total"]
            assert abs(rate - record["value"]) <= 0.051, f"{path.name}: {record['id']}"
        assert SHARED not in json.dumps(record), f"{record['id']} names a local folder"


def test_add_record_merges_by_id_and_rejects_incomplete_records(tmp_path):
    record = {key: None for key in results.REQUIRED_KEYS}
    record.update(id="a", topic="t", value=1.0, unit="ms", date="2026-12-22")
    target = tmp_path / "results" / "speed.json"
    results.add_record(target, record)
    results.add_record(target, {**record, "id": "b"})
    results.add_record(target, {**record, "value": 2.0})
    stored = results.read_records(target)
    assert [(r["id"], r["value"]) for r in stored] == [("a", 2.0), ("b", 1.0)]
    assert list(target.parent.iterdir()) == [target]  # no temporary file left behind
    with pytest.raises(ValueError, match="missing keys"):
        results.add_record(target, {"id": "c"})
    with pytest.raises(ValueError, match="correct and total"):
        results.add_record(target, {**record, "correct": 3, "total": 2})


def _docs() -> list[Path]:
    return sorted((ROOT / "docs").glob("*.md"))


def test_readme_and_guides_are_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 300
    for page in _docs():
        assert len(page.read_text().splitlines()) <= 400, f"{page.name} is over 400 lines"


def test_no_doc_names_a_folder_beside_the_repository():
    pages = [ROOT / "README.md", ROOT / "CHANGELOG.md", *_docs()]
    pages += sorted((ROOT / "src" / "sgdn" / "pretrained").glob("*.md"))
    for page in pages:
        assert SHARED not in page.read_text(), f"{page.relative_to(ROOT)} names {SHARED}"
