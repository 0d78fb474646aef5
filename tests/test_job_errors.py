"""Input errors found by the job keep the contract: one line naming the file and key, and a
``report.json`` (status ``error``) in the job folder, checked before the computation."""

from __future__ import annotations

import json
import time

import pytest
from click.testing import CliRunner

from trajgen.cli import cli

from .conftest import CELLS, SAMPLES, head_of_path, write_cell_variant

CELL = CELLS / "pa10_roughing.yaml"
PATH = SAMPLES / "reference_last" / "roughing.csv"


@pytest.mark.parametrize("where", ["cell", "option"])
def test_unknown_format_names_its_file_and_writes_the_report(tmp_path, where):
    if where == "cell":
        def edit(d):
            d["output"]["formats"] = ["csv", "rapidd"]
        cell = write_cell_variant(tmp_path, CELL, edit)
        extra: list[str] = []
    else:
        cell, extra = CELL, ["--format", "rapidd"]
    out = tmp_path / "job"
    t0 = time.perf_counter()
    res = CliRunner().invoke(cli, ["run", str(cell), str(PATH), "--out", str(out), "--no-report", *extra])
    dt = time.perf_counter() - t0
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert len(line.splitlines()) == 1 and "unknown program format 'rapidd'" in line and "rapid" in line
    if where == "cell":
        assert str(cell) in line and "key 'output.formats'" in line
    else:
        assert "key '--format'" in line
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "error" and rep["error"]["kind"] == "input"
    assert "rapidd" in rep["error"]["message"]
    assert sorted(p.name for p in out.iterdir()) == ["report.json"]
    assert dt < 10.0  # before the 421-waypoint integration, not after it


def test_a_known_format_list_still_runs(tmp_path):
    short = head_of_path(tmp_path, PATH, 6)
    res = CliRunner().invoke(cli, ["run", str(CELL), str(short), "--out", str(tmp_path / "j"), "--no-report",
                                   "--format", "json"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "j" / "program.json").is_file() and (tmp_path / "j" / "program.csv").is_file()
