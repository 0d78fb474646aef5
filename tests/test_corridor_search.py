"""The global corridor search and the recovering local stage on the real robot models."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from trajgen.inputs.build import build_setup
from trajgen.job import JobRequest, run_job
from trajgen.solve.corridor import CorridorSettings, choose_layers, search_corridor, search_levels, solve_ik
from trajgen.solve.corridor.search import CorridorSearch, virtual_grid

from .conftest import rows_of_path, write_cell_variant
from .suite_v1 import suite_v1_case

ROOT = Path(__file__).resolve().parent.parent
CELL = ROOT / "cells" / "pa10_roughing.yaml"
PATH = ROOT / "cad_samples" / "reference_last" / "roughing.csv"


def _cell_copy(tmp: Path, extra_obstacles: list[dict] | None = None) -> Path:
    return write_cell_variant(tmp, CELL, lambda d: d["obstacles"].extend(extra_obstacles or []))


@pytest.fixture(scope="module")
def demo_head(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("corridor")
    path = rows_of_path(tmp / "head.csv", PATH, slice(0, 80))
    return build_setup(JobRequest(cell=CELL, path=path, out=tmp / "out"))


def test_layers_keep_the_ends_and_follow_fast_turns():
    """Every k-th waypoint, both ends, and a layer wherever the frame turned past the bound."""
    poses = [pin.SE3(pin.exp3(np.array([0.0, 0.0, math.radians(3.0 * i)])), np.zeros(3)) for i in range(50)]
    wps = choose_layers(poses, max_layers=5, turn=math.radians(20.0))
    assert wps[0] == 0 and wps[-1] == 49
    gaps = np.diff(wps)
    assert gaps.max() <= 13
    turned = [3.0 * (b - a) for a, b in zip(wps[:-1], wps[1:], strict=True)]
    assert max(turned) <= 21.0


def test_layers_for_a_free_roll_follow_the_normal_only():
    """With a free roll about the normal, a turn about the normal (a raster's pass end) spends no
    layer; a turn of the normal itself does, as without."""
    about_n = [pin.SE3(pin.exp3(np.array([0.0, 0.0, math.radians(10.0 * i)])), np.zeros(3)) for i in range(40)]
    assert choose_layers(about_n, max_layers=3, turn=math.radians(20.0), free_roll=True) == [0, 20, 39]
    assert len(choose_layers(about_n, max_layers=3, turn=math.radians(20.0), cap=64)) > 10
    tilt = [pin.SE3(pin.exp3(np.array([math.radians(3.0 * i), 0.0, 0.0])), np.zeros(3)) for i in range(50)]
    assert choose_layers(tilt, 5, math.radians(20.0), free_roll=True) == choose_layers(tilt, 5, math.radians(20.0))


def test_virtual_grid_spans_the_ranges_within_the_cell_budget():
    """Angular joints on a grid from limit to limit; a full turn is not sampled twice."""
    st = CorridorSettings(max_cells=30)
    cells, steps = virtual_grid(np.radians([-85.0, -45.0]), np.radians([60.0, 45.0]), (False, False), st)
    assert len(cells) <= 30
    assert cells[:, 0].min() == pytest.approx(math.radians(-85))
    assert cells[:, 0].max() == pytest.approx(math.radians(60))
    full, _ = virtual_grid(np.array([-math.pi]), np.array([math.pi]), (False,), st)
    wrapped = np.mod(full[:, 0] + math.pi, 2 * math.pi)
    assert len(np.unique(np.round(wrapped, 9))) == len(full)


def test_ik_meets_the_contact_task(demo_head):
    """Damped least squares from a perturbed configuration lands on the task within tolerance."""
    s = demo_head
    st = CorridorSettings()
    q0 = np.concatenate([s.robot.home, s.tool.neutral()])
    q, ok, it = solve_ik(s.task, q0, s.poses[0], st.ik_iterations, st)
    assert ok and it > 0
    ev = s.task.evaluate(q, s.poses[0])
    assert ev.position_error <= st.ik_position_tol and ev.orientation_error <= st.ik_orientation_tol
    np.testing.assert_array_equal(q[s.robot.n :], q0[s.robot.n :])  # the virtual joints were held
    # with the evaluation at the solution (what the task-Jacobian manipulability reads) or without
    # it: the same iterates, and the evaluation is the task's own there
    from trajgen.solve.ik import dls

    q1, ok1, it1, ev1 = dls(s.task, q0, s.poses[0], st.ik_iterations, st, evaluation=True)
    q2, ok2, it2, ev2 = dls(s.task, q0, s.poses[0], st.ik_iterations, st, evaluation=False)
    assert ok1 and ok2 and it1 == it2 == it and ev2 is None
    np.testing.assert_array_equal(q1, q)
    np.testing.assert_array_equal(q2, q)
    np.testing.assert_allclose(ev1.jacobian, ev.jacobian, rtol=0, atol=1e-12)
    np.testing.assert_allclose(ev1.error, ev.error, rtol=0, atol=1e-15)


@pytest.mark.parametrize("level", ["fine", "coarse"])
def test_corridor_meets_the_task_and_the_limits(demo_head, level):
    """Each corridor configuration is on the path at its waypoint, inside every limit, and clear
    (at both levels of the search; the coarse one with fewer samples)."""
    s = demo_head
    c = search_corridor(s.integrator, s.poses, s.s_mm, [s.robot.home, *s.robot_seeds], level=level)
    assert c.found and c.q is not None and not c.failures
    assert c.stats["level"] == level
    if level == "coarse":
        fine = search_corridor(s.integrator, s.poses, s.s_mm, [s.robot.home, *s.robot_seeds])
        assert c.stats["samples"] <= fine.stats["samples"] // 2
    assert c.waypoints[0] == 0 and c.waypoints[-1] == len(s.poses) - 1
    n = s.robot.n
    lo = np.concatenate([s.robot.lower, s.tool.lower])
    hi = np.concatenate([s.robot.upper, s.tool.upper])
    dmin = s.cell.optimize.clearance_min
    for w, q in zip(c.waypoints, c.q, strict=True):
        ev = s.task.evaluate(q, s.poses[w])
        assert ev.position_error < 1e-5 and ev.orientation_error < 1e-4
        assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
        assert not s.scene.in_collision(q[:n])
        closest = min(pd.distance for pd in s.scene.distances(q[:n], within=math.inf))
        assert closest >= dmin - 1e-6
    # the corridor moves plausibly: no robot joint jumps more than the edge check between entries
    steps = np.abs(np.diff(c.q[:, :n], axis=0)).max(axis=1)
    assert steps.max() <= math.radians(45.0)
    summary = c.summary()
    assert summary["found"] is True and summary["min_clearance_mm"] >= dmin * 1e3 - 1e-6


def test_no_corridor_under_a_plate_is_infeasible_not_a_solver_failure(tmp_path):
    """A plate just over the wheel leaves no room for the last at any sample: the job says
    ``infeasible`` with the limiting constraint, writes no program, and exits 3."""
    plate = {"name": "guard_plate", "box_mm": [400, 400, 10], "pose": {"xyz": [650, 0, 445], "rpy_deg": [0, 0, 0]}}
    cell = _cell_copy(tmp_path, [plate])
    path = rows_of_path(tmp_path / "p.csv", PATH, slice(20, 32))
    res = run_job(JobRequest(cell=cell, path=path, out=tmp_path / "out", report_html=False))
    assert res.status == "not_converged" and res.exit_code == 3
    gs = res.report["global_search"]
    assert gs["diagnosis"] == "infeasible" and gs["corridor"]["found"] is False
    fails = res.report["failures"]
    assert fails and all(f["kind"] == "infeasible" for f in fails)
    assert all(f["limiting"] in ("joint_limit", "collision", "singularity", "unreachable") for f in fails)
    assert all(f["where"] for f in fails if f["limiting"] != "unreachable")
    assert not (tmp_path / "out" / "program.csv").exists()


def test_screened_clearance_reports_the_exact_best_margin(tmp_path, monkeypatch):
    """The search stops a sample's clearance check at the first pair below the threshold, but an
    ``infeasible`` verdict reports the best margin reached exactly: the same failures, to the bit,
    as a search whose every check measures the closest pair."""
    plate = {"name": "guard_plate", "box_mm": [400, 400, 10], "pose": {"xyz": [650, 0, 445], "rpy_deg": [0, 0, 0]}}
    cell = _cell_copy(tmp_path, [plate])
    path = rows_of_path(tmp_path / "p.csv", PATH, slice(20, 32))
    s = build_setup(JobRequest(cell=cell, path=path, out=tmp_path / "out"))
    starts = [s.robot.home, *s.robot_seeds]
    clearance = s.integrator.monitors[[m.name for m in s.integrator.monitors].index("clearance")]
    screen = clearance.screen
    stopped = []

    def counted(ctx, below):
        v, exact = screen(ctx, below)
        stopped.append(not exact)
        return v, exact

    monkeypatch.setattr(clearance, "screen", counted)
    s1 = CorridorSearch(s.integrator)
    c1 = s1.search(s.poses, s.s_mm, starts)
    assert not c1.found and c1.failures
    assert sum(stopped) > 10  # samples in collision whose check stopped early
    monkeypatch.setattr(clearance, "screen", lambda ctx, below: (clearance.evaluate(ctx), True))
    s2 = CorridorSearch(s.integrator)
    c2 = s2.search(s.poses, s.s_mm, starts)
    assert c1.failures == c2.failures
    # every sample of the layers without a sample within the limits (here: all) carries its exact margin
    assert [smp.worst for row in s1.samples for smp in row] == [smp.worst for row in s2.samples for smp in row]


def test_recovery_is_deterministic(demo_head):
    """Two recovering runs from the same inputs give the same configurations, bit for bit."""
    s = demo_head
    c = search_corridor(s.integrator, s.poses, s.s_mm, [s.robot.home, *s.robot_seeds])
    n = s.robot.n
    runs = []
    for _ in range(2):
        s.integrator.settings.null_gain = 1.0
        res = s.integrator.run_recovering(s.poses, s.s_mm, c.q[0][:n], [c.q[0][n:]], reference=c.reference)
        runs.append(res)
    assert runs[0].q.tobytes() == runs[1].q.tobytes()
    assert runs[0].adaptations == runs[1].adaptations
    assert runs[0].converged
    # following the corridor keeps the configuration near it where the objectives leave freedom
    gap = [np.abs(runs[0].q[w][:n] - q[:n]).max() for w, q in zip(c.waypoints, c.q, strict=True)]
    assert max(gap) < s.integrator.reference_drift


def test_global_only_baseline_runs_through_the_python_api(tmp_path):
    """The robustness suite's baseline mode (the sampled corridor alone, interpolated) is a
    request of the Python API: accepted there, and reported as its own stage."""
    path = rows_of_path(tmp_path / "head.csv", PATH, slice(0, 40))
    res = run_job(JobRequest(cell=CELL, path=path, out=tmp_path / "job", report_html=False, verify=False,
                             global_search="global_only"))
    gs = res.report["global_search"]
    assert gs["stage"] in ("global_only", "none") and gs["corridor"]["found"] in (True, False)


def test_lazy_loop_ends_with_unsolved_samples_in_the_graph(demo_head):
    """Past ``rounds`` the lazy loop checks every remaining sample at once; samples where IK found
    nothing count as checked (they broke the loop's end condition: the search never returned)."""
    s = demo_head
    st = CorridorSettings(rounds=0, max_rounds=4)
    cs = CorridorSearch(s.integrator, st)
    c = cs.search(s.poses, s.s_mm, [s.robot.home, *s.robot_seeds])
    unsolved = [smp for row in cs.samples for smp in row if not smp.solved]
    assert unsolved  # the premise: the graph holds samples without a solution
    assert all(smp.checked for smp in unsolved)
    assert c.stats["rounds"] <= st.max_rounds + 2
    assert all(smp.checked or smp.hard for row in cs.samples for smp in row)


def test_first_layer_branches_come_from_a_cell_within_reach(tmp_path):
    """Where no start reaches the contact at the grid cell nearest the tool's neutral, the first
    layer's branches come from the nearest cells that are reached (the first suite design's case 10, PA-10:
    the search reported the whole path unreachable, and the job still converged locally)."""
    cell, path = suite_v1_case("pa10_roughing_reach", tmp_path)
    s = build_setup(JobRequest(cell, path, tmp_path / "out"))
    cs = CorridorSearch(s.integrator)
    st, tool, rob = cs.st, s.tool, s.robot
    cells, _ = virtual_grid(tool.lower, tool.upper, tuple(tool.prismatic), st)
    mid = int(np.argmin(np.abs(cells - tool.neutral()[None, :]).sum(axis=1)))
    starts = [rob.home, *s.robot_seeds]
    P = s.poses[0]
    reached = [solve_ik(s.task, np.concatenate([np.clip(qr, rob.lower, rob.upper), cells[mid]]), P,
                        st.ik_iterations, st)[1] for qr in starts]
    assert not any(reached)  # the premise: that cell's contact is out of reach from every start
    grid = cs._first_layer(P, starts, cells)
    solved = [smp for row in grid for smp in row if smp.solved]
    assert len(solved) >= len(cells) // 2
    for smp in solved:
        ev = s.task.evaluate(smp.q, P)
        assert ev.position_error <= st.ik_position_tol and ev.orientation_error <= st.ik_orientation_tol
    c = search_corridor(s.integrator, s.poses, s.s_mm, starts)
    assert c.found



def test_continuation_steps_through_layers_the_cap_spread(tmp_path):
    """Where the layer cap spreads the layers wider than ``layer_turn`` (the first suite design's case 30, a
    593-waypoint raster on the PA-10 with a brush: the normal turns 25° within a gap), the tracks
    step through the waypoints between two layers; the search then finds the corridor (it found
    none with the tracks jumping the gap: the job converged only by its recovery from home)."""
    cell, path = suite_v1_case("pa10_brush_raster_spread", tmp_path)
    s = build_setup(JobRequest(cell, path, tmp_path / "out"))
    st = CorridorSettings()
    wps = choose_layers(s.poses, st.max_layers, st.layer_turn, st.layer_cap, free_roll=True)
    z = [p.rotation[:, 2] for p in s.poses]
    gaps = zip(wps[:-1], wps[1:], strict=True)
    widest = max(max(math.acos(min(1.0, float(z[a] @ z[i]))) for i in range(a, b)) for a, b in gaps)
    assert widest > st.layer_turn * 1.2  # the premise: the cap spread some layers
    c = search_corridor(s.integrator, s.poses, s.s_mm, [s.robot.home, *s.robot_seeds])
    assert c.found


def _breaks(search, poses) -> int:
    """Track transitions between two layers, both solved, that move a robot joint farther than the
    edges allow: the track jumped to another branch."""
    n = search.n
    reach = search._reaches(poses, search.layer_waypoints, search.grid_steps)
    out = 0
    for li in range(1, len(search.samples)):
        # (the tracks by index: a layer may hold more samples than its neighbour, added where a gap was walked)
        for a, b in zip(search.samples[li - 1], search.samples[li], strict=False):
            if a.solved and b.solved and (np.abs(b.q[:n] - a.q[:n]) > reach[li - 1][:n]).any():
                out += 1
    return out


def test_a_track_that_jumps_walks_the_stretch_on_its_own_branch(tmp_path):
    """The first suite design's case 37 (a toe raster on the UR5 with a round brush: its pass ends turn the frame
    by 40-50° per waypoint): where a track's solve at the next layer lands on another branch, the
    track walks there in small steps from its own last solution instead. Far fewer tracks then
    break the edges' reach, and the walked solution meets the task at its waypoint."""
    cell, path = suite_v1_case("ur5_brush_raster_jumps", tmp_path)
    s = build_setup(JobRequest(cell, path, tmp_path / "out"))
    starts = [s.robot.home, *s.robot_seeds]
    counts = {}
    for steps in (0, CorridorSettings().jump_steps):
        search = CorridorSearch(s.integrator, CorridorSettings(jump_steps=steps))
        search.search(s.poses, s.s_mm, starts)
        counts[steps] = _breaks(search, s.poses)
    assert counts[0] > 100
    assert counts[CorridorSettings().jump_steps] < 0.6 * counts[0]
    # the walk itself: from a solution at a layer to the next one, meeting the task there
    search = CorridorSearch(s.integrator)
    search.search(s.poses, s.s_mm, starts)
    wa, wb = search.layer_waypoints[2], search.layer_waypoints[3]
    q0 = next(smp.q for smp in search.samples[2] if smp.solved)
    q, ev = search._walk(q0, wa, wb, s.poses)
    assert ev.position_error <= 2e-6 and ev.orientation_error <= 2e-5
    assert np.allclose(q, search._ik(q, s.poses[wb], 5)[0], atol=1e-6)


def test_refined_corridor_meets_the_task_at_every_waypoint(demo_head):
    """Corridor.refined: a configuration per waypoint, each meeting the contact task to the IK's
    tolerance, within the joint limits, continuous (the largest joint step between neighbours is
    below the step rule), and at the corridor's own waypoints its configurations (within 0.06°:
    the PA-10 has seven joints, and the solve may settle on a neighbour on its self-motion)."""
    s = demo_head
    c = search_corridor(s.integrator, s.poses, s.s_mm, [s.robot.home, *s.robot_seeds], level="coarse")
    assert c.found
    r = c.refined(s.integrator.task, s.poses, s.s_mm)
    n = s.integrator.n
    assert r.q.shape == (len(s.poses), c.q.shape[1]) and r.waypoints == list(range(len(s.poses)))
    for P, q in zip(s.poses, r.q, strict=True):
        ev = s.integrator.task.evaluate(q, P)
        assert ev.position_error <= 2e-6 and ev.orientation_error <= 2e-5
    assert np.all(r.q[:, :n] >= s.robot.lower) and np.all(r.q[:, :n] <= s.robot.upper)
    assert np.abs(np.diff(r.q[:, :n], axis=0)).max() < math.radians(5.0)
    for w, q in zip(c.waypoints, c.q, strict=True):
        assert np.abs(r.q[w] - q).max() < 1e-3  # (a 7-joint arm: a neighbour on its self-motion)


def test_the_dense_beam_is_a_motion_that_passes_every_waypoint_check(demo_head):
    """The dense beam's corridor taken as the motion itself (``interpolated``: what the job writes
    when following it fails): a configuration at every waypoint, on the path, passing every
    waypoint check of the integrator."""
    from trajgen.solve.corridor.beam import search_beam
    from trajgen.solve.plan import interpolated

    s = demo_head
    c = search_beam(s.integrator, s.poses, s.s_mm, [s.robot.home, *s.robot_seeds])
    assert c.found and c.waypoints == list(range(len(s.poses)))
    motion = interpolated(s.integrator, s.poses, s.s_mm, c)
    assert motion.converged, motion.failures[:3]
    tol = s.integrator.settings
    assert max(r.position_error for r in motion.records) <= tol.tol_position
    assert max(r.orientation_error for r in motion.records) <= tol.tol_orientation


def test_a_job_the_local_starts_fail_is_ok_through_the_global_stage(tmp_path):
    """The first suite design's case 4 of seed 17 (a Panda holding a court last against the
    grinding disc; the local starts end against the wheel hood): the job is ok through the global
    stage, its program verifies, and the same inputs give the same program bytes."""
    from trajgen.verify import verify_job

    cell, path = suite_v1_case("panda_roughing_hood", tmp_path)
    outs = []
    for k in range(2):
        res = run_job(JobRequest(cell, path, tmp_path / f"out{k}", report_html=False))
        # the result the user needs: ok, on the path, verified, the same bytes twice (which stage's
        # motion it is depends on the last bits of this CPU's floats)
        assert res.status == "ok"
        assert res.report["global_search"]["diagnosis"] == ""
        assert res.report["metrics"]["max_position_error_mm"] <= 0.1  # the default tolerance
        outs.append((tmp_path / f"out{k}" / "program.csv").read_bytes())
    assert outs[0] == outs[1]
    assert verify_job(tmp_path / "out0").ok


def test_a_path_end_near_a_joint_limit_retracts_within_the_limits(tmp_path):
    """The first suite design's case 0 of seed 17 (PA-10): the path ends 0.3° from W2's limit (through the corridor
    motion). The closed loop's lift-off pose 10 mm up leaves that limit; the retract does not use
    such a pose, so the written program stays within the limits and the job's own verification
    passes (before, verify found W2 past its limit on 73 retract samples and the job failed)."""
    cell, path = suite_v1_case("pa10_roughing_limit_end", tmp_path)
    res = run_job(JobRequest(cell, path, tmp_path / "out", report_html=False))
    assert res.status == "ok" and res.report["verify"]["ok"] is True
    s = build_setup(JobRequest(cell, path, tmp_path / "x"))
    rows = [ln.split(",") for ln in (tmp_path / "out" / "program.csv").read_text().splitlines() if ln[:1].isdigit()]
    q = np.array([[float(x) for x in r[1: 1 + s.robot.n]] for r in rows])
    assert np.all(q >= s.robot.lower - 1e-9) and np.all(q <= s.robot.upper + 1e-9)


def test_levels_coarse_first_on_a_loop_and_fine_only_on_a_raster():
    """The coarse level runs first where it has at most 60 % of the fine level's layers (a
    roughing loop), not on a raster, whose pass ends put a layer at every turn at both levels."""
    loop = build_setup(JobRequest(cell=CELL, path=PATH, out=Path("unused")))
    raster = build_setup(JobRequest(cell=ROOT / "cells" / "abb_finishing.yaml",
                                    path=ROOT / "cad_samples" / "reference_last" / "spray.csv",
                                    out=Path("unused"), tool="spray"))
    assert search_levels(loop.poses) == ["coarse", "fine"]
    assert search_levels(raster.poses) == ["fine"]
    st = CorridorSettings()
    co = st.level("coarse")
    fine_n = len(choose_layers(loop.poses, st.max_layers, st.layer_turn, st.layer_cap))
    coarse_n = len(choose_layers(loop.poses, co.max_layers, co.layer_turn, co.layer_cap))
    assert coarse_n <= 0.6 * fine_n
    with pytest.raises(ValueError):
        st.level("medium")


def test_always_mode_converges_on_the_demo(tmp_path):
    """``global_search: always`` on the demo: the search runs and finds a corridor, and the job
    converges with its program written within the limits and the clearance."""
    res = run_job(JobRequest(cell=CELL, path=PATH, out=tmp_path / "out", report_html=False,
                             global_search="always"))
    assert res.status == "ok" and res.exit_code == 0
    gs = res.report["global_search"]
    assert gs["diagnosis"] == "" and gs["corridor"]["found"] is True  # the search ran (always) and found one
    assert (tmp_path / "out" / "program.csv").is_file()
    assert res.report["metrics"]["min_joint_margin_deg"] > 0.0
    assert res.report["metrics"]["min_clearance_mm"] >= 5.0


def test_a_beam_that_dies_goes_back_and_passes_wider(tmp_path):
    """Where the narrow beam dies (the first suite design's case 10, PA-10, near waypoint 265), the
    beam goes back and runs that stretch wider, from the candidates kept there: the motion is found
    at the narrow beam's cost elsewhere, and it meets every waypoint's checks."""
    from trajgen.solve.corridor.beam import BeamSettings, search_beam
    from trajgen.solve.plan import interpolated

    cell, path = suite_v1_case("pa10_roughing_reach", tmp_path)
    s = build_setup(JobRequest(cell, path, tmp_path / "out"))
    starts = [s.robot.home, *s.robot_seeds]
    fine = (math.radians(6.0),)  # one spread (the families' pass would carry this case narrow)
    narrow = search_beam(s.integrator, s.poses, s.s_mm, starts, BeamSettings(widths=(6,), spreads=fine))
    if narrow.found:  # the premise depends on the last bits of this CPU's floats
        pytest.skip("the narrow beam alone reaches the end on this machine")
    c = search_beam(s.integrator, s.poses, s.s_mm, starts, BeamSettings(spreads=fine))
    assert c.found
    died = narrow.stats["reached"] + 1
    assert c.stats["widened"] and all(w > 6 for _, w in c.stats["widened"])
    assert any(abs(at - died) <= 2 for at, _ in c.stats["widened"])
    assert interpolated(s.integrator, s.poses, s.s_mm, c).converged


def test_the_beam_keeps_a_posture_family_that_is_dearer_now(tmp_path):
    """Seed 27's case 15 (a PA-10 holding a rotary brush over a boot's upper, waypoints 0–90): the
    only motion past waypoint 54 keeps the wrist a half turn from the family that is cheapest from
    the start, whose many members fill a beam spread only 6° apart until it dies there against W2's
    limit. With one configuration of every family selected first the beam carries that family
    through, and its motion meets every waypoint's checks."""
    from trajgen.solve.corridor.beam import BeamSettings, search_beam
    from trajgen.solve.plan import interpolated

    cell, path = suite_v1_case("pa10_brush_upper_wrist", tmp_path)
    s = build_setup(JobRequest(cell, path, tmp_path / "out"))
    starts = [s.robot.home, *s.robot_seeds]
    one_spread = search_beam(s.integrator, s.poses, s.s_mm, starts, BeamSettings(spreads=(math.radians(6.0),)))
    if one_spread.found:  # the premise depends on the last bits of this CPU's floats
        pytest.skip("the beam spread 6° apart reaches the end on this machine")
    c = search_beam(s.integrator, s.poses, s.s_mm, starts)
    assert c.found
    assert interpolated(s.integrator, s.poses, s.s_mm, c).converged


def test_free_rolls_are_continuous_and_inside_their_ranges_where_they_can_be():
    """A free roll (a full turn of range) turned by a whole turn is the same contact: the beam's
    motion takes each roll continuous along the path where that keeps it in its range, and a roll
    that winds further than its range keeps the beam's own values, each in range (seed 26's case 19:
    unwrapped, a roller's phi left [−270°, 90°] by 5° and every waypoint failed its limit)."""
    from trajgen.solve.corridor.beam import _continuous_rolls

    lo, hi = np.radians([-270.0, -360.0]), np.radians([90.0, 0.0])
    # column 0 winds from 80° on past 90° (to 100°): no whole turn keeps that inside [−270°, 90°]
    wind = np.radians([80.0, 85.0, 89.0, -266.0, -260.0])
    # column 1 steps across ±180° (the beam's values a turn apart): continuous, it fits [−360°, 0°]
    cross = np.radians([-100.0, -170.0, 175.0, 160.0, 150.0])
    out = _continuous_rolls(np.column_stack([wind, cross]), lo, hi)
    assert np.allclose(out[:, 0], wind)
    assert np.allclose(np.degrees(out[:, 1]), [-100.0, -170.0, -185.0, -200.0, -210.0])
    assert np.all(out >= lo) and np.all(out <= hi)
