"""``trajgen verify`` is a function of the job folder: verifying twice gives the same result, and
the job's own verify (in its process, with the robot model and the scene it built) equals the
command line's, which reloads the inputs (the bundled PA-10 roughing demo)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
from click.testing import CliRunner

from trajgen.cli import cli
from trajgen.job import JobRequest, run_job
from trajgen.verify import MOTION_SAMPLES, PROCESS_SAMPLES, VerifyResult, verify_job

from .conftest import CELLS, ROOT, SAMPLES


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """The demo job (`make demo`'s first job) without its HTML report."""
    out = tmp_path_factory.mktemp("verify_demo") / "demo"
    req = JobRequest(CELLS / "pa10_roughing.yaml", SAMPLES / "reference_last" / "roughing.csv", out,
                     report_html=False)
    res = run_job(req)
    assert res.status == "ok", res.message
    return out, res


def _content(r: VerifyResult) -> dict:
    """Everything verify found, without the wall time."""
    d = r.as_dict()
    d.pop("seconds")
    return d


def test_verify_twice_gives_the_same_result(demo):
    """Two runs on one folder: the same summary (every worst value to the bit), the same
    violations, the same report.json block; the clearance check looks at the fixed number of
    samples, not at the clock."""
    out, _ = demo
    a, b = verify_job(out), verify_job(out)
    assert a.ok, [str(v) for v in a.violations]
    assert _content(a) == _content(b)
    assert a.report_block() == b.report_block()
    phases = [ln.rsplit(",", 1)[1] for ln in (out / "program.csv").read_text().splitlines()
              if ln and not ln.startswith(("#", "t,"))]
    n_proc = phases.count("process")
    n_motion = sum(p in ("approach", "retract") for p in phases)
    k = math.ceil(n_proc / PROCESS_SAMPLES)
    picks = len(range(0, n_proc, k)) + (1 if (n_proc - 1) % k else 0)
    assert a.summary["clearance"].checked == 421 + picks
    assert f"(k = {k})" in a.summary["clearance"].note
    k_m = math.ceil(n_motion / MOTION_SAMPLES)
    assert f"every k-th of {n_motion} samples (k = {k_m})" in a.summary["motion_collision"].note


def test_in_process_verify_equals_the_cli_verify_on_the_demo(demo):
    """report.json's verify block, written by the job from its own setup, is what
    `trajgen verify --json` finds from the files: verdict, each check's count, worst value,
    limit and note, and the least clearance (mm)."""
    out, res = demo
    block = json.loads((out / "report.json").read_text())["verify"]
    assert block == json.loads(json.dumps(res.report["verify"]))
    assert block["ok"] is True and block["violations"] == 0
    run = CliRunner().invoke(cli, ["verify", str(out), "--json"], catch_exceptions=False)
    assert run.exit_code == 0, run.output
    doc = json.loads(run.output)
    assert doc["ok"] is True
    assert list(block["checks"]) == list(doc["summary"])
    for name, row in block["checks"].items():
        s = doc["summary"][name]
        assert row["checked"] == s["checked"] and row["violations"] == s["violations"], name
        assert row.get("worst") == (None if s["worst"] is None else round(s["worst"], 6)), name
        assert row.get("limit") == (None if s["limit"] is None else round(s["limit"], 6)), name
        assert row.get("note", "") == s["note"], name
    least = doc["summary"]["clearance"]["worst"]
    assert block["least_clearance_mm"] == round(least, 3)
    # the exact least clearance is the integrator's figure up to its own (waypoint-only) sampling
    assert least <= res.report["metrics"]["min_clearance_mm"] + 1e-3


def test_verify_does_not_import_the_job_module():
    """The checker depends on the builder, not on the job it checks (no job <-> verify cycle)."""
    code = "import sys, trajgen.verify; sys.exit('trajgen.job' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          env={"PYTHONPATH": str(ROOT), "PATH": ""})
    assert done.returncode == 0, done.stderr


def test_clearance_budget_option_is_ignored_with_a_warning(demo):
    """The former --clearance-budget is accepted but ignored, with a warning on stderr; --samples
    sets the number of process samples (the note names the stride)."""
    out, _ = demo
    run = CliRunner().invoke(cli, ["verify", str(out), "--json", "--samples", "100", "--clearance-budget", "5"],
                             catch_exceptions=False)
    assert run.exit_code == 0
    assert "--clearance-budget is no longer used" in run.stderr
    doc = json.loads(run.stdout)
    n_proc = int(doc["summary"]["clearance"]["note"].split(" of ")[1].split()[0])
    assert f"(k = {math.ceil(n_proc / 100)})" in doc["summary"]["clearance"]["note"]
