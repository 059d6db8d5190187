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


def test_the_command_line_parser_builds_without_torch():
    """``sgdn --help`` (and a mistyped flag) answer without loading torch (about 2 s here)."""
    import subprocess
    import sys

    code = "import sys, sgdn.cli; sgdn.cli.build_parser(); print('torch' in sys.modules)"
    said = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert said.stdout.strip() == "False"


def test_read_number_lines_handles_crlf_separators_and_names_the_line(tmp_path):
    from sgdn.io import read_number_lines

    path = tmp_path / "g.txt"
    path.write_bytes(b"1;2;3\r\n\r\n4;NaN;6\r\n")
    records = read_number_lines(path, 3, "'a;b;c'", sep=";")
    assert [n for n, _ in records] == [1, 3]
    assert records[0][1] == [1.0, 2.0, 3.0] and records[1][1][1] != records[1][1][1]  # NaN kept
    path.write_text("1 2\n3 4 5\n")
    with pytest.raises(ValueError, match=r"g\.txt:2: expected 'a b', got '3 4 5'"):
        read_number_lines(path, 2, "'a b'")
