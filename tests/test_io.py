"""Atomic writes leave either the old file or the new one, never a partial file."""

import pytest

from sgdn.io import atomic_write, atomic_write_json


def test_atomic_write_replaces_and_cleans_up(tmp_path):
    target = tmp_path / "sub" / "out.json"
    atomic_write_json(target, {"a": 1})
    assert target.read_text().strip().startswith("{")

    def crash(handle):
        handle.write(b"partial")
        raise RuntimeError("disk on fire")

    with pytest.raises(RuntimeError):
        atomic_write(target, crash)
    assert '"a": 1' in target.read_text()  # the old content survives
    assert [p.name for p in target.parent.iterdir()] == ["out.json"]  # no temp file left


def test_cli_without_command_prints_help(capsys):
    from sgdn.cli import main

    assert main([]) == 2
    assert "eval-predictions" in capsys.readouterr().out
