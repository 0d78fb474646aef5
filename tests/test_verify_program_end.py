"""``trajgen verify`` refuses a program.csv that is cut short or whose phases were changed.

The program must end at rest at the retract's end pose (home), with the rows report.json
states, and its ``phase`` column must run approach, process, retract where waypoints.csv's
timing puts them (DESIGN.md §4.3, §5)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from click.testing import CliRunner

from trajgen.cli import cli
from trajgen.job import JobRequest, run_job
from trajgen.verify import verify_job

from .conftest import CELLS, SAMPLES, head_of_path


@pytest.fixture(scope="module")
def job(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("program_end")
    path = head_of_path(base, SAMPLES / "reference_last" / "roughing.csv", 8)
    res = run_job(JobRequest(CELLS / "pa10_roughing.yaml", path, base / "job", report_html=False,
                             formats=["csv"]))
    assert res.status == "ok"
    return base / "job"


def _copy(job: Path, tmp_path: Path) -> Path:
    """The job and its path file at the same depth: the report's relative input locations hold."""
    for f in job.parent.iterdir():
        if f.is_file():
            shutil.copy(f, tmp_path / f.name)
    dst = tmp_path / job.name
    shutil.copytree(job, dst)
    return dst


def _program(job: Path) -> tuple[list[str], list[int]]:
    """program.csv lines and the indices of its data rows (after the comments and the header)."""
    lines = (job / "program.csv").read_text().splitlines()
    head = next(i for i, ln in enumerate(lines) if ln.startswith("t,"))
    return lines, list(range(head + 1, len(lines)))


def _set_phase(lines: list[str], i: int, phase: str) -> None:
    cells = lines[i].split(",")
    cells[-1] = phase
    lines[i] = ",".join(cells)


def _write(job: Path, lines: list[str]) -> None:
    (job / "program.csv").write_text("\n".join(lines) + "\n")


def _verify(job: Path):
    res = verify_job(job)
    assert res.s_mm is not None  # the inputs were found: the full check ran
    return res


def _kinds(job: Path) -> dict[str, int]:
    res = _verify(job)
    out: dict[str, int] = {}
    for v in res.violations:
        out[v.kind] = out.get(v.kind, 0) + 1
    return out


def test_the_written_job_passes(job):
    res = verify_job(job)
    assert res.ok, [str(v) for v in res.violations]
    assert res.summary["program_end"].checked > 300 and res.summary["program_end"].violations == 0


@pytest.mark.parametrize("cut", [300, 40, 1])
def test_a_program_with_its_last_rows_cut_fails(job, tmp_path, cut):
    j = _copy(job, tmp_path)
    lines, rows = _program(j)
    _write(j, lines[: len(lines) - cut])
    kinds = _kinds(j)
    assert kinds.get("program_end", 0) >= 1, kinds
    res = CliRunner().invoke(cli, ["verify", str(j)])
    assert res.exit_code == 3 and "program_end" in res.output


def test_a_cut_program_fails_even_with_a_matching_report(job, tmp_path):
    """Cut 300 rows and edit report.json's samples and duration to match: the end pose and the
    velocity at the end still give it away."""
    j = _copy(job, tmp_path)
    lines, rows = _program(j)
    lines = lines[:-300]
    _write(j, lines)
    rep = json.loads((j / "report.json").read_text())
    rep["metrics"]["samples"] = len(rows) - 300
    rep["metrics"]["duration_s"] = float(lines[-1].split(",")[0])
    (j / "report.json").write_text(json.dumps(rep, indent=2))
    msgs = [str(v) for v in _verify(j).violations if v.kind == "program_end"]
    assert any("home" in m for m in msgs) and any("at rest" in m for m in msgs), msgs


def _phase_rows(lines: list[str], rows: list[int]) -> dict[str, list[int]]:
    out: dict[str, list[int]] = {}
    for i in rows:
        out.setdefault(lines[i].rsplit(",", 1)[1], []).append(i)
    return out


@pytest.mark.parametrize("change", ["middle", "last_process", "first_retract", "last_approach", "first_process",
                                    "unknown"])
def test_a_changed_phase_value_fails(job, tmp_path, change):
    j = _copy(job, tmp_path)
    lines, rows = _program(j)
    by = _phase_rows(lines, rows)
    assert list(by) == ["approach", "process", "retract"]
    row, value = {
        "middle": (by["process"][len(by["process"]) // 2], "retract"),
        "last_process": (by["process"][-1], "retract"),
        "first_retract": (by["retract"][0], "process"),
        "last_approach": (by["approach"][-1], "process"),
        "first_process": (by["process"][0], "approach"),
        "unknown": (by["retract"][5], "retreat"),
    }[change]
    _set_phase(lines, row, value)
    _write(j, lines)
    bad = [v for v in _verify(j).violations if v.kind == "phase"]
    assert bad, change
    # named at the changed row (file line row + 1), or at the process boundary it moved
    assert any(abs(v.line - (row + 1)) <= 1 for v in bad), [str(v) for v in bad]
