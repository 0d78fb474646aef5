"""Transfer moves (approach/retract) around obstacles, and the corridor's handling of turns.

On the bundled PA-10 roughing cell with one extra obstacle, a 100 mm box standing where the
straight joint-space approach from home to the lift-off pose passes its wrist: the planner
must find a way around it, the job must write a program that ``trajgen verify`` passes.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from trajgen.inputs.build import build_setup
from trajgen.job import JobRequest, run_job
from trajgen.retime.approach import jerk_limited_move
from trajgen.solve.corridor.search import CorridorSearch, nearest_turn, solve_ik
from trajgen.solve.transfer import TransferPlanner, TransferSettings
from trajgen.verify import verify_job

from .conftest import head_of_path, write_cell_variant

ROOT = Path(__file__).resolve().parent.parent
CELL = ROOT / "cells" / "pa10_roughing.yaml"
PATH = ROOT / "cad_samples" / "reference_last" / "roughing.csv"
FINISHING = ROOT / "cells" / "abb_finishing.yaml"
CREAM = ROOT / "cad_samples" / "reference_last" / "cream.csv"
#: a box where the straight approach home → lift-off passes the PA-10's wrist (found by forward
#: kinematics half-way along that move on the demo's first waypoint)
POST = {"name": "post", "box_mm": [100, 100, 100], "pose": {"xyz": [294, -544, 516], "rpy_deg": [0, 0, 0]}}
#: the demo's lift-off configuration at its first waypoint (deg), a free target beyond the post
LIFT_DEG = [-7.2, 30.9, 85.9, 123.0, 57.4, 58.4, -172.9]


@pytest.fixture(scope="module")
def post_job(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("transfer")
    cell = write_cell_variant(tmp, CELL, lambda d: d["obstacles"].append(POST))
    path = head_of_path(tmp, PATH, 30)
    return cell, path, build_setup(JobRequest(cell=cell, path=path, out=tmp / "setup"))


def test_planner_goes_around_the_post(post_job):
    """The straight move is blocked; the planned path joins the same ends and every configuration
    on it, at a quarter of the planner's check spacing, is free on the exact geometry."""
    _, _, setup = post_job
    scene, r = setup.scene, setup.robot
    target = np.radians(LIFT_DEG)
    assert not scene.in_collision(r.home) and not scene.in_collision(target)
    planner = TransferPlanner(scene, r.lower, r.upper)
    assert not planner.segment_free(r.home, target)
    path = planner.plan(r.home, target)
    assert path is not None and len(path) >= 3
    assert np.array_equal(path[0], r.home) and np.array_equal(path[-1], target)
    fine = TransferSettings().resolution / 4
    for a, b in zip(path[:-1], path[1:], strict=True):
        m = math.ceil(float(np.abs(b - a).max()) / fine)
        for k in range(m + 1):
            q = a + (b - a) * (k / m)
            assert r.within_limits(q)
            assert not scene.in_collision(q), (k, m)
    again = TransferPlanner(scene, r.lower, r.upper).plan(r.home, target)
    assert len(again) == len(path) and all(np.array_equal(x, y) for x, y in zip(again, path, strict=True))


def test_planner_reports_no_path_to_a_blocked_target(post_job):
    """A target inside the post is not reachable: None, within the iteration budget."""
    _, _, setup = post_job
    scene, r = setup.scene, setup.robot
    target = np.radians(LIFT_DEG)
    planner = TransferPlanner(scene, r.lower, r.upper, TransferSettings(iterations=60, margin=2.0))
    assert planner.plan(r.home, target) is None  # 2 m margin: no configuration is free


def test_straight_legs_follow_the_segment():
    """Phase-synchronised ruckig legs run on the straight joint-space segment q0 → q1."""
    q0, q1 = np.zeros(3), np.array([1.0, -0.3, 0.05])
    _, q, _, _ = jerk_limited_move(q0, q1, [1.0, 2.0, 3.0], [2.0, 4.0, 6.0], None, 250.0, straight=True)
    s = (q - q0) @ (q1 - q0) / float((q1 - q0) @ (q1 - q0))
    assert np.abs(q - (q0 + s[:, None] * (q1 - q0))).max() < 1e-9
    _, qt, _, _ = jerk_limited_move(q0, q1, [1.0, 2.0, 3.0], [2.0, 4.0, 6.0], None, 250.0)
    st = (qt - q0) @ (q1 - q0) / float((q1 - q0) @ (q1 - q0))
    assert np.abs(qt - (q0 + st[:, None] * (q1 - q0))).max() > 1e-4  # time sync alone bends the path


def test_job_approaches_around_the_post_and_verifies(post_job, tmp_path):
    """The job plans its approach around the post (stops at via points on the way) and the
    written program passes trajgen verify, motion collisions included."""
    cell, path, _ = post_job
    out = tmp_path / "job"
    res = run_job(JobRequest(cell=cell, path=path, out=out, report_html=False))
    assert res.status == "ok", res.report.get("failures")
    v = verify_job(out)
    assert v.ok, [str(x) for x in v.violations][:3]
    # the straight move it replaced touches the post (test_planner_goes_around_the_post): the
    # approach passes far from the straight line home → lift-off somewhere on its way
    rows = [ln.split(",") for ln in (out / "program.csv").read_text().splitlines() if ln and not ln.startswith("#")]
    header, body = rows[0], rows[1:]
    joints = [i for i, h in enumerate(header) if h not in ("t", "phase")]
    q = np.array([[float(r[i]) for i in joints] for r in body if r[header.index("phase")] == "approach"])
    home, lift = q[0], np.radians(LIFT_DEG)
    s = np.clip((q - home) @ (lift - home) / float((lift - home) @ (lift - home)), 0.0, 1.0)
    off = np.abs(q - (home + s[:, None] * (lift - home))).max()
    assert off > math.radians(10.0)


def test_nearest_turn_keeps_the_pose_and_the_limits():
    """Whole turns only, only on joints whose range holds more than one turn, the value nearest ref."""
    lo = np.radians([-360.0, -170.0, -360.0])
    hi = np.radians([360.0, 170.0, 360.0])
    q = np.radians([290.0, 160.0, -300.0])
    ref = np.radians([-110.0, -160.0, 350.0])
    out = nearest_turn(q, ref, lo, hi)
    assert np.allclose(np.degrees(out), [-70.0, 160.0, 60.0])
    assert np.all(out >= lo) and np.all(out <= hi)
    turns = (out - q) / (2 * math.pi)
    assert np.allclose(turns, np.round(turns))


def test_free_roll_takes_up_the_frame_turn(tmp_path):
    """The brush's θ absorbs a turn of the contact frame about its normal with the robot held:
    afterwards the task error is (numerically) zero without any robot motion."""
    path = head_of_path(tmp_path, CREAM, 5)
    setup = build_setup(JobRequest(cell=FINISHING, path=path, out=tmp_path / "o", tool="brush"))
    cs = CorridorSearch(setup.integrator)
    P = setup.poses[0]
    q0 = np.concatenate([setup.robot.home, setup.integrator.task.tool.neutral()])
    q, ok, _ = solve_ik(cs.task, q0, P, 200, cs.st)
    assert ok
    rolls = np.array([cs.n], dtype=int)  # θ
    turned = P * pin.SE3(pin.exp3(np.array([0.0, 0.0, math.radians(40.0)])), np.zeros(3))
    before = float(np.linalg.norm(cs.task.evaluate(q, turned).error))
    q2 = cs._absorb(q, turned, rolls)
    after = float(np.linalg.norm(cs.task.evaluate(q2, turned).error))
    assert before > 0.5 and after < 1e-6  # the IK tolerance is 2e-5 rad
    assert np.array_equal(q2[: cs.n], q[: cs.n])
    dtheta = math.degrees(q2[cs.n] - q[cs.n])
    assert min(abs(dtheta - 40.0), abs(dtheta + 40.0), abs(abs(dtheta) - 320.0)) < 1e-3


def test_no_transfer_found_is_a_collision_failure_and_no_program(post_job, tmp_path, monkeypatch):
    """With the planner given no budget, the approach around the post is not found: the job does
    not converge, with a ``collision`` failure on the approach naming the pair, and writes no
    program (a program that would crash is not written)."""
    import dataclasses

    import trajgen.job.assembly as job_module

    @dataclasses.dataclass
    class NoBudget(TransferSettings):
        iterations: int = 0

    monkeypatch.setattr(job_module, "TransferSettings", NoBudget)
    cell, path, _ = post_job
    out = tmp_path / "job"
    res = run_job(JobRequest(cell=cell, path=path, out=out, report_html=False))
    assert res.status == "not_converged" and res.exit_code == 3
    (f,) = [f for f in res.report["failures"] if f["kind"] == "collision"]
    assert f["waypoint"] == 0 and f["where"].startswith("approach: ") and "post" in f["where"]
    assert f["unit"] == "mm" and f["threshold"] == 5.0
    assert not (out / "program.csv").exists()


def test_a_path_end_without_a_lift_off_pose_is_entered_by_the_direct_move(tmp_path, monkeypatch):
    """Where no configuration holds the contact a few mm off the tool (a path end the arm reaches
    only in contact; issue 26's suite case 50 of seed 26, a Panda roughing loop), the approach and
    retract are the moves between home and the path itself, checked and planned like the others:
    the path that converged is not thrown away. Here every lift-off is made unreachable."""
    import trajgen.job.assembly as job
    from trajgen.errors import NotConvergedError
    from trajgen.failures import Failure, FailureKind, Quantity
    from trajgen.verify import verify_job

    def unreachable(setup, q_full, P, distance, waypoint=0):
        raise NotConvergedError("no lift-off", [Failure(FailureKind.UNREACHABLE, waypoint, 0.0, 1.0, 1e-3,
                                                        Quantity.LENGTH, "approach/retract lift-off")])

    monkeypatch.setattr(job, "lift_off", unreachable)
    res = run_job(JobRequest(CELL, head_of_path(tmp_path, PATH, 20), tmp_path / "out", report_html=False))
    assert res.status == "ok", res.report.get("failures")
    assert verify_job(tmp_path / "out").ok
