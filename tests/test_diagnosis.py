"""report.json's ``warnings`` and ``causes`` (trajgen.diagnosis) on jobs that fail for one known
reason each (tests/failing_jobs.py): the cause, its figure within 10 % of the value the
construction fixes, its direction, one entry per cause; the beyond-reach demo job fails at once;
the advice names only commands and options that exist."""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import click
import numpy as np
import pytest
import yaml

from trajgen.cli import cli
from trajgen.diagnosis import CAUSE_KINDS, diagnose, find_kinks, precheck, reach_outcome
from trajgen.inputs.build import build_setup
from trajgen.inputs.pathfile import read_path
from trajgen.job import JobRequest, run_job

from . import failing_jobs as fj
from .conftest import CELLS, SAMPLES, bundled_jobs

COS_10 = math.cos(math.radians(10.0))


def _run(job: fj.FailingJob, out: Path):
    res = run_job(JobRequest(job.cell, job.path, out, report_html=False))
    assert res.status == "not_converged" and res.exit_code == 3, res.report.get("error")
    return res


@pytest.fixture(scope="module")
def failed(tmp_path_factory) -> dict:
    """The three failing jobs, each built and run once."""
    root = tmp_path_factory.mktemp("failing")
    out = {}
    for name in ("out_of_reach", "box_in_the_way", "joint_past_limit"):
        job = getattr(fj, name)(root / name)
        out[name] = (job, _run(job, root / f"{name}_job").report)
    return out


@pytest.fixture(scope="module")
def kinked(tmp_path_factory):
    """The roughing cell on a path whose feed direction turns 40° between two waypoints, run once
    (the disc's virtual joints may absorb a turn about the normal: it converges or fails)."""
    root = tmp_path_factory.mktemp("kinked")
    job = fj.path_with_kink(root / "in")
    return job, run_job(JobRequest(job.cell, job.path, root / "job", report_html=False))


def _within(value: float, expected: float, share: float = 0.10) -> bool:
    return abs(value - expected) <= share * abs(expected)


def test_out_of_reach_names_the_deficit_and_the_direction(failed):
    """The tool stands 150 mm beyond the wrist's reach: one ``reach`` cause, the deficit within
    10 % of the geometry's at its worst waypoint, the direction towards the shoulder."""
    job, rep = failed["out_of_reach"]
    assert rep["global_search"]["stage"] == "reach"  # decided before the local starts
    assert [c["kind"] for c in rep["causes"]] == ["reach"]
    c = rep["causes"][0]
    w = c["worst_waypoint"]
    assert _within(c["figures"]["deficit_mm"], job.expect["deficits_mm"][w])
    assert float(np.dot(c["figures"]["direction"], job.expect["directions"][w])) > COS_10
    assert c["blocked_fraction"] == 1.0 and c["bodies"] == ["tip"]
    last_s = rep["failures"][0]["last_s_mm"]
    assert c["stretches"] == [{"waypoint": 0, "last_waypoint": 15, "s_mm": 0.0, "last_s_mm": last_s}]
    assert any("tools.tip.pose.xyz" in a for a in c["advice"]) and any("robot.base.xyz" in a for a in c["advice"])
    assert [w["code"] for w in rep["warnings"]] == ["reach"]
    f = rep["failures"][0]
    assert (f["kind"], f["limiting"], f["unit"]) == ("infeasible", "unreachable", "mm")


def test_box_in_the_way_names_the_box_the_clearance_and_where_to_move_it(failed):
    """The box 2 mm from the held last where it comes closest: the collision cause first, the box
    and the last named and drawn red, the clearance within 10 %, the box's move away from the last."""
    job, rep = failed["box_in_the_way"]
    c = rep["causes"][0]
    assert c["kind"] == "collision"
    assert "guard_box" in c["figures"]["pair"] and set(c["bodies"]) == {"guard_box", "workpiece"}
    gaps = job.expect["gaps_mm"]
    named = [gaps[w] for st in c["stretches"] for w in range(st["waypoint"], st["last_waypoint"] + 1)]
    assert _within(c["figures"]["distance_mm"], min(named))  # the clearance where the cause says it is
    assert float(np.dot(c["figures"]["direction"], job.expect["direction"])) > COS_10
    assert c["figures"]["move_mm"] > 5.0 - min(named)  # at least back to clearance_min
    assert all(gaps[s["waypoint"]] < 5.0 for s in c["stretches"])  # the stretches are where it is too close
    assert sum(k["kind"] == "collision" for k in rep["causes"]) == 1
    assert any("obstacles[0].pose.xyz (guard_box)" in a for a in c["advice"])


def test_a_kink_of_the_path_is_named_as_the_cause(kinked):
    """The feed direction turns 40° between two waypoints: a warning at start says it turns faster
    than the gate allows; where the job fails, the path is the cause (its turn within 10 %, the two
    waypoints) and no cause blames the robot or the cell there; where the disc's virtual joints
    absorb the turn (a turn about the normal), the job is ok and its program verified."""
    job, res = kinked
    rep = res.report
    w = next(w for w in rep["warnings"] if w["code"] == "path_turns_fast")
    assert w["waypoint"] <= job.expect["waypoints"][0] and w["last_waypoint"] >= job.expect["waypoints"][1]
    assert rep["path_quality"]["within_gate"] is False and rep["path_quality"]["kinks"]
    if res.status == "ok":
        assert rep["verify"]["ok"] is True
        return
    assert res.status == "not_converged"
    c = rep["causes"][0]
    assert c["kind"] == "path_kink"
    assert _within(c["figures"]["turn_deg"], job.expect["turn_deg"])
    assert c["figures"]["waypoints"] == job.expect["waypoints"]
    assert c["bodies"] == []
    at = job.expect["waypoints"][1]
    for other in rep["causes"][1:]:
        assert not any(s["waypoint"] <= at <= s["last_waypoint"] for s in other["stretches"]), other


def test_a_joint_past_its_limit_names_the_joint_the_degrees_and_what_buys_them(failed):
    """joint_1's range starts 20° beyond the azimuth the wrist needs: the joint-limit cause, the
    degrees past the limit within 10 % (the most any waypoint needs), and a turn of the tool about
    the robot's first axis into the range (checked pointwise) as advice."""
    job, rep = failed["joint_past_limit"]
    c = rep["causes"][0]
    assert c["kind"] == "joint_limit"
    fig = c["figures"]
    assert fig["joint"] == job.expect["joint"] and fig["limit"] == "lower"
    assert math.isclose(fig["limit_deg"], job.expect["limit_deg"], abs_tol=1e-6)
    assert _within(fig["past_limit_deg"], max(job.expect["past_deg"]))
    change = fig["placement_change"]
    assert change["kind"] == "turn_about_first_axis" and np.sign(change["amount"]) == job.expect["turn_sign"]
    assert change["min_margin_deg"] > 0
    assert c["bodies"] == ["link_1"]


def test_one_entry_per_cause_and_every_failure_under_one(failed):
    """No two causes share a kind and what they name; every failure lies under a cause's
    stretches; causes are ranked by the share of the path they block; no advice is repeated."""
    for name, (_, rep) in failed.items():
        causes = rep["causes"]
        assert causes, name
        keys = [(c["kind"], tuple(c["bodies"]), c["figures"].get("joint"), c["figures"].get("pair")) for c in causes]
        assert len(set(keys)) == len(keys), name
        assert all(c["kind"] in CAUSE_KINDS for c in causes)
        fr = [c["blocked_fraction"] for c in causes]
        assert fr == sorted(fr, reverse=True), name
        for f in rep["failures"]:
            under = [c for c in causes
                     if any(s["waypoint"] <= f["waypoint"] <= s["last_waypoint"] for s in c["stretches"])]
            assert under, (name, f)
        for c in causes:
            assert len(c["advice"]) == len(set(c["advice"])) and c["summary"] and 0 < c["blocked_fraction"] <= 1
            assert 0 <= c["worst_waypoint"] and set(c) >= {"kind", "summary", "figures", "advice", "stretches",
                                                           "blocked_fraction", "worst_waypoint", "bodies"}


def _cli_words() -> tuple[set[str], set[str]]:
    """Every command path (``path roughing``) and every option (``--max-turn-deg``) of the CLI."""
    commands, options = set(), set()

    def walk(cmd: click.Command, prefix: str) -> None:
        for p in cmd.params:
            options.update(o for o in p.opts if o.startswith("--"))
        if isinstance(cmd, click.Group):
            for name, sub in cmd.commands.items():
                commands.add(f"{prefix} {name}".strip())
                walk(sub, f"{prefix} {name}")

    walk(cli, "")
    return commands, options


def test_advice_names_only_commands_and_options_that_exist(failed):
    commands, options = _cli_words()
    texts = [a for _, rep in failed.values() for c in rep["causes"] for a in c["advice"]]
    texts += [w["message"] for _, rep in failed.values() for w in rep["warnings"]]
    assert texts
    for t in texts:
        for opt in re.findall(r"(?<![\w-])--[a-z][a-z-]*", t):
            assert opt in options, (opt, t)
        for cmd in re.findall(r"trajgen ((?:[a-z]+)(?: [a-z]+)?)", t):
            words = cmd.split()
            assert " ".join(words) in commands or words[0] in commands, (cmd, t)


def test_the_demo_cell_with_its_base_a_metre_away_fails_at_once(tmp_path, roughing_cell, roughing_path):
    """The bundled roughing cell with the robot base moved 1 m away from the disc: ``infeasible``
    from the reach check within 3 s (no HTML report), the deficit in mm and the direction towards
    the robot in report.json, no local start run."""
    data = yaml.safe_load(roughing_cell.read_text())
    data["robot"]["urdf"] = str((CELLS / data["robot"]["urdf"]).resolve())
    data["workpiece"]["mesh"] = str((CELLS / data["workpiece"]["mesh"]).resolve())
    data["robot"]["base"]["xyz"] = [-1000, 0, 0]
    cell = tmp_path / "far.yaml"
    cell.write_text(yaml.safe_dump(data, sort_keys=False))
    cpu = time.process_time()
    res = run_job(JobRequest(cell, roughing_path, tmp_path / "job", report_html=False))
    cpu = time.process_time() - cpu
    assert res.exit_code == 3 and res.steps == 0
    # this process's CPU time (the wall time, res.timings["total"], depends on what else the machine runs:
    # 1.4 s at load 3, in bench/bench_reach.py)
    assert cpu <= 3.0, (cpu, res.timings)
    rep = res.report
    c = rep["causes"][0]
    assert c["kind"] == "reach" and c["figures"]["deficit_mm"] > 300.0  # the arm (1 m) cannot bridge it
    assert c["figures"]["direction"][0] < -0.9  # the disc would have to come towards the robot (−x)
    assert rep["reach"]["blocked"] == rep["reach"]["sampled"] and rep["failures"][0]["kind"] == "infeasible"
    assert "mm" in rep["warnings"][0]["message"] and rep["warnings"][0]["deficit_mm"] > 300.0


@pytest.mark.parametrize("cell,path,tool", bundled_jobs().values(), ids=list(bundled_jobs()))
def test_the_reach_check_passes_every_bundled_job(tmp_path, cell, path, tool):
    """Every bundled job converges: the reach check must find every sampled waypoint reachable,
    and the bundled paths raise no start-up warning."""
    setup = build_setup(JobRequest(CELLS / cell, SAMPLES / path, tmp_path, tool=tool))
    pre = precheck(setup, SAMPLES / path)
    assert pre.reach.ok and not pre.blocked
    assert all(p.deficit == 0.0 for p in pre.reach.points)
    assert pre.warnings == []
    assert pre.quality["within_gate"] and pre.kinks == []


def test_path_quality_from_the_header_and_a_rejected_path_warns(tmp_path, roughing_cell, roughing_path):
    """A derived path's ``quality_*`` header figures go into path_quality; a path that the gate
    refused (``*.rejected.csv``) raises ``path_failed_gate`` at start."""
    lines = roughing_path.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if not ln.startswith("#")]
    extra = ["# quality_turn_max_deg_per_mm: 3.840 at waypoints 12-16 (s = 18.0-24.0 mm)",
             "# quality_coverage: 0.990"]
    for name in ("derived.csv", "loop.rejected.csv"):
        p = tmp_path / name
        p.write_text("\n".join(head + extra + body) + "\n")
        setup = build_setup(JobRequest(roughing_cell, p, tmp_path / "out"))
        pre = precheck(setup, p)
        assert pre.quality["derived"] and pre.quality["header"]["turn_max_deg_per_mm"] == 3.84
        assert pre.quality["header"]["coverage"] == 0.99
        codes = [w["code"] for w in pre.warnings]
        assert codes == (["path_failed_gate"] if name.endswith(".rejected.csv") else [])


def test_find_kinks_on_a_corner_and_not_on_a_smooth_arc(tmp_path):
    """A corner of 40° in the feed direction is one kink between its two waypoints; an arc of
    radius 30 mm (1.9°/mm) is none."""
    s = np.arange(0.0, 60.0, 1.5)
    pts = np.column_stack([s, np.zeros_like(s), np.zeros_like(s)])
    normals = np.tile([0.0, 0.0, 1.0], (len(s), 1))
    tangents = np.tile([1.0, 0.0, 0.0], (len(s), 1))
    k = 20
    a = math.radians(40.0)
    tangents[k:] = [math.cos(a), math.sin(a), 0.0]
    path = read_path(_write(tmp_path / "corner.csv", pts, normals, tangents, "roughing"))
    kinks = find_kinks(path)
    assert len(kinks) == 1 and kinks[0].at == (k - 1, k) and abs(kinks[0].turn_deg - 40.0) < 1e-3
    r = 30.0
    th = s / r
    arc = np.column_stack([r * np.sin(th), r - r * np.cos(th), np.zeros_like(th)])
    tan = np.column_stack([np.cos(th), np.sin(th), np.zeros_like(th)])
    nor = np.column_stack([np.sin(th), -np.cos(th), np.zeros_like(th)])  # in the plane: the frame turns
    assert find_kinks(read_path(_write(tmp_path / "arc.csv", arc, nor, tan, "roughing"))) == []


def _write(p: Path, pts, normals, tangents, op: str) -> Path:
    rows = ["# trajgen-path 1", f"# operation: {op}", "x,y,z,nx,ny,nz,tx,ty,tz"]
    rows += [",".join(f"{v:.6f}" for v in (*a, *b, *c)) for a, b, c in zip(pts, normals, tangents, strict=True)]
    p.write_text("\n".join(rows) + "\n")
    return p


def test_failures_at_a_kink_are_put_down_to_the_path_and_others_are_not(tmp_path):
    """A joint limit and a clearance failure at the path's 40° corner become one ``path_kink``
    cause that lists them; a clearance failure 15 mm past the corner stays a collision cause."""
    job = fj.path_with_kink(tmp_path)
    setup = build_setup(JobRequest(job.cell, job.path, tmp_path / "out"))
    pre = precheck(setup, job.path)
    result = reach_outcome(setup, pre).result  # configurations at every waypoint (the held contact)
    near = [{"kind": "joint_limit", "waypoint": 12, "last_waypoint": 13, "worst_waypoint": 12, "value": -3.0,
             "threshold": 0.0, "unit": "deg", "where": "W1", "count": 2},
            {"kind": "collision", "waypoint": 11, "last_waypoint": 12, "worst_waypoint": 12, "value": 1.0,
             "threshold": 5.0, "unit": "mm", "where": "workpiece|wheel_hood_top", "count": 2}]
    far = [{"kind": "collision", "waypoint": 25, "last_waypoint": 27, "worst_waypoint": 26, "value": 2.0,
            "threshold": 5.0, "unit": "mm", "where": "workpiece|wheel_hood_top", "count": 3}]
    causes = diagnose(setup, near + far, pre, result)
    assert sorted(c["kind"] for c in causes) == ["collision", "path_kink"]
    kink = next(c for c in causes if c["kind"] == "path_kink")
    assert kink["figures"]["failures"] == ["collision workpiece|wheel_hood_top", "joint_limit W1"]
    assert kink["stretches"] == [{"waypoint": 11, "last_waypoint": 13, "s_mm": round(float(setup.s_mm[11]), 3),
                                  "last_s_mm": round(float(setup.s_mm[13]), 3)}]
    coll = next(c for c in causes if c["kind"] == "collision")
    assert coll["stretches"][0]["waypoint"] == 25 and "wheel_hood_top" in coll["bodies"]


def test_every_cause_shows_a_waypoint_of_its_own_stretches(failed):
    """The 3-D views show a cause at its ``worst_waypoint``: always a waypoint the cause's own
    stretches (and so the failure list) contain."""
    for name, (_, rep) in failed.items():
        for c in rep["causes"]:
            w = c["worst_waypoint"]
            assert any(s["waypoint"] <= w <= s["last_waypoint"] for s in c["stretches"]), (name, c["kind"], w)
