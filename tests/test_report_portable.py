"""The report's portability step (machine paths out) and the content stamp of its inputs."""

from __future__ import annotations

import sys
from pathlib import Path

from threep_analysis.reporting.portable import main, make_portable, replacements
from threep_analysis.reporting.stamp import stamp_text


def test_machine_paths_are_replaced_outside_data_uris(tmp_path: Path) -> None:
    raw = tmp_path / "raw"
    pairs = replacements({"raw_dir": raw}, cwd=tmp_path / "work")
    py = sys.executable
    text = (f'"params": "stage={py} -m x, dataset={raw}/quick, res={tmp_path}/work/results"'
            f' <img src="data:image/png;base64,AAAA{tmp_path}/workBBBB">')
    new, n = make_portable(text, pairs)
    assert n == 3
    assert '"stage=python -m x, dataset=[raw_dir]/quick, res=./results"' in new
    assert str(tmp_path) in new.split("base64,")[1]  # embedded data left untouched


def test_portable_cli_rewrites_in_place_and_reports_a_missing_file(tmp_path: Path, capsys) -> None:
    report = tmp_path / "report.html"
    report.write_text(f"<p>{tmp_path}/data/raw/x/trials.csv</p>", encoding="utf-8")
    assert main([str(report), "--dir", f"raw_dir={tmp_path / 'data' / 'raw'}"]) == 0
    assert report.read_text(encoding="utf-8") == "<p>[raw_dir]/x/trials.csv</p>"
    assert "1 machine path(s) replaced" in capsys.readouterr().out
    assert main([str(tmp_path / "missing.html")]) == 2
    assert "missing.html: cannot read the report" in capsys.readouterr().err


def test_stamp_changes_with_content_not_with_mtime_or_order(tmp_path: Path) -> None:
    a, b = tmp_path / "a.png", tmp_path / "b.rst"
    a.write_bytes(b"png")
    b.write_text("caption")
    first = stamp_text([a, b], ["dataset: x"])
    assert stamp_text([b, a, a], ["dataset: x"]) == first
    a.write_bytes(b"png")  # rewritten, same bytes
    assert stamp_text([a, b], ["dataset: x"]) == first
    b.write_text("caption, edited")
    assert stamp_text([a, b], ["dataset: x"]) != first
    assert stamp_text([a, b], ["dataset: y"]) != stamp_text([a, b], ["dataset: x"])
