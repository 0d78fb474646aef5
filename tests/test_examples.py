"""The numbered scripts in examples/ run and do what they say (each a few seconds: path slices)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def run(script: str, *args: str, cwd: Path) -> str:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    res = subprocess.run([sys.executable, str(EXAMPLES / script), *args], cwd=cwd, env=env,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    return res.stdout


def test_the_examples_are_numbered_and_documented():
    scripts = sorted(p.name for p in EXAMPLES.glob("[0-9][0-9]_*.py"))
    assert scripts == ["01_one_job.py", "02_custom_objective.py", "03_custom_tool.py", "04_read_report.py"]
    guide = (ROOT / "docs" / "extending.md").read_text()
    assert all(s in guide for s in scripts)


def test_one_job_then_read_its_report(tmp_path):
    out = run("01_one_job.py", str(tmp_path / "job"), cwd=tmp_path)
    assert "status: ok (exit code 0)" in out
    report = json.loads((tmp_path / "job" / "report.json").read_text())
    assert report["status"] == "ok" and report["verify"]["ok"]
    assert {"program.csv", "program.src"} <= set(report["outputs"])
    text = run("04_read_report.py", str(tmp_path / "job"), cwd=tmp_path)
    assert "job: ok" in text and f"min_clearance_mm = {report['metrics']['min_clearance_mm']}" in text
    assert "program.csv, program.dat, program.src" in text


def test_custom_objective(tmp_path):
    out = run("02_custom_objective.py", cwd=tmp_path)
    without, with_ = _two_numbers(out)  # "... 39.18 deg without 'posture', 38.50 deg with it"
    assert 0.0 < with_ < without  # the pull towards home lowers the mean deviation


def _two_numbers(text: str) -> tuple[float, float]:
    words = text.replace(",", " ").split()
    nums = [float(w) for w in words if w.replace(".", "", 1).isdigit()]
    assert len(nums) >= 2, text
    return nums[-2], nums[-1]


def test_custom_tool(tmp_path):
    out = run("03_custom_tool.py", str(tmp_path / "belt"), cwd=tmp_path)
    assert "status: ok" in out and "'u':" in out and "'theta':" in out
    head = (tmp_path / "belt" / "waypoints.csv").read_text().splitlines()[0].split(",")
    assert head[-2:] == ["u", "theta"]  # the new tool's virtual joints in the job's outputs
