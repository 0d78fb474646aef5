"""The ``clearance`` and ``position`` / ``velocity`` / ``acceleration`` / ``jerk`` checks of
``trajgen verify`` on constructed programs, each violating one property (issue 34: every check
is proven by a test that breaks it).

The programs are built here row by row, against a stand-in robot (limits only) and a stand-in
scene (the distance of a configuration is its first joint value, in m), so the checks run in
milliseconds: these are the tests the mutation run (``make mutation``) relies on; the job-folder
tests in test_verify.py break the same checks on real jobs."""

from __future__ import annotations

import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from trajgen.model.scene import PairDistance
from trajgen.verify import clearance, limits
from trajgen.verify.result import VerifyResult

RATE = 250.0
DMIN = 0.005  # clearance_min, m
RHO = 0.05  # clearance_influence, m


def _program(q: np.ndarray, phase: list[str] | str = "process", t: np.ndarray | None = None):
    """program.csv's content as read: rows at RATE unless ``t``, file lines from 4 on (3 header
    lines)."""
    from trajgen.jobfiles.reader import Program

    q = np.atleast_2d(np.asarray(q, dtype=float))
    m = len(q)
    if isinstance(phase, str):
        phase = [phase] * m
    t = np.arange(m) / RATE if t is None else np.asarray(t, dtype=float)
    return Program(t, q, ["J1", "J2"], np.array(phase), [k + 4 for k in range(m)], RATE)


def _result() -> VerifyResult:
    return VerifyResult(Path("job"))


class _Scene:
    """Distance of q to the obstacle = q[0] (m) in the exact geometry; the fast one (convex hulls,
    ``exact=False``) 15 mm closer, as a hull is never farther than its mesh; a collision where
    q[1] > 0.5 (fcl's BVH report: distance 0 with the flag); nothing within ``within`` → None."""

    def closest(self, q, within=None, exact=False):
        d = 0.0 if q[1] > 0.5 else float(q[0]) - (0.0 if exact is True else 0.015)
        if d > within:
            return None
        z = np.zeros(3)
        return PairDistance("wrist", "probe", d, z, z, 1, None, collision=bool(q[1] > 0.5))


def _clearance_setup(scene=True, dmin: float = DMIN):
    return SimpleNamespace(
        scene=_Scene() if scene else None,
        cell=SimpleNamespace(optimize=SimpleNamespace(clearance_min=dmin, clearance_influence=RHO)),
        robot=SimpleNamespace(n=2),
    )


def _check_clearance(prog, qr_wp=None, dmin: float = DMIN, **kw) -> VerifyResult:
    res = _result()
    clearance.check(_clearance_setup(dmin=dmin), prog, qr_wp, res, **kw)
    return res


def _at(d_mm: float, m: int = 50) -> np.ndarray:
    """m process rows, every one d_mm from the obstacle."""
    q = np.zeros((m, 2))
    q[:, 0] = d_mm * 1e-3
    return q


# --- clearance ------------------------------------------------------------------------------


def test_a_program_that_keeps_its_clearance_passes():
    res = _check_clearance(_program(_at(20.0)), qr_wp=_at(30.0, 3))
    assert res.ok
    s = res.summary["clearance"]
    assert s.checked == 3 + 50 and s.violations == 0
    assert s.worst == pytest.approx(20.0, abs=1e-6) and s.limit == pytest.approx(5.0)
    assert s.unit == "mm" and "3 waypoints" in s.note and "(k = 1)" in s.note
    assert "pairs beyond 50 mm count as clear" in s.note
    assert "0 waypoints" in _check_clearance(_program(_at(20.0))).summary["clearance"].note


def test_the_clearance_is_measured_on_the_exact_geometry():
    """20 mm from the mesh, 5 mm from its convex hull: the program keeps its clearance."""
    res = _check_clearance(_program(_at(20.0)), qr_wp=_at(20.0, 2))
    assert res.ok and res.summary["clearance"].worst == pytest.approx(20.0, abs=1e-6)


def test_a_sample_below_clearance_min_without_contact_is_refused():
    """Issue 34's mutant ``if pd.collision:``: 3 mm from the obstacle, nothing touches, verify
    refuses on ``clearance`` at that row."""
    q = _at(20.0)
    q[17, 0] = 3e-3
    prog = _program(q)
    res = _check_clearance(prog)
    assert not res.ok
    assert [v.kind for v in res.violations] == ["clearance"]
    v = res.violations[0]
    assert v.file == "program.csv" and v.sample == 17 and v.line == prog.lines[17]
    assert v.value == pytest.approx(3.0, abs=1e-6) and v.limit == pytest.approx(5.0)
    assert v.unit == "mm" and v.where == "wrist|probe"
    assert "distance 3.000 mm < clearance_min 5 mm" in v.message and "wrist|probe" in v.message
    s = res.summary["clearance"]
    assert s.violations == 1 and s.worst == pytest.approx(3.0, abs=1e-6)
    q[30, 0] = 4e-3
    s = _check_clearance(_program(q)).summary["clearance"]
    assert s.violations == 2 and s.worst == pytest.approx(3.0, abs=1e-6)


def test_a_sample_at_clearance_min_passes():
    """clearance_min is the least distance allowed (≥ passes)."""
    assert _check_clearance(_program(_at(DMIN * 1e3))).ok


def test_touching_is_a_collision():
    """Distance 0 (and below: penetration), or fcl's collision flag, is ``collision``, not
    ``clearance``."""
    for d_mm in (0.0, -1.0):
        q = _at(20.0)
        q[5, 0] = d_mm * 1e-3
        assert [v.kind for v in _check_clearance(_program(q)).violations] == ["collision"], d_mm
    q = _at(20.0)
    q[5, 1] = 1.0  # the flag
    assert [v.kind for v in _check_clearance(_program(q)).violations] == ["collision"]


def test_a_collision_is_refused_even_with_no_clearance_asked():
    """clearance_min 0: a distance of 0 is allowed, a collision (fcl's flag) still is not."""
    q = _at(20.0)
    q[5, 1] = 1.0
    res = _check_clearance(_program(q), dmin=0.0)
    assert [v.kind for v in res.violations] == ["collision"]


def test_pairs_beyond_the_influence_distance_count_as_clear():
    res = _check_clearance(_program(_at(80.0)), qr_wp=_at(80.0, 2))
    assert res.ok
    assert res.summary["clearance"].worst == pytest.approx(RHO * 1e3)
    assert res.summary["clearance"].checked == 2 + 50


def test_a_waypoint_below_clearance_min_is_named_by_its_index():
    wp = _at(20.0, 4)
    wp[2, 0] = 2e-3
    res = _check_clearance(_program(_at(20.0)), qr_wp=wp)
    assert [(v.kind, v.waypoint) for v in res.violations] == [("clearance", 2)]
    assert res.violations[0].file is None and res.summary["clearance"].worst == pytest.approx(2.0, abs=1e-6)


def test_only_process_rows_are_sampled():
    """Approach and retract rows are the motion-collision check's (motion_collision.py): a close
    approach row does not count here."""
    q = _at(20.0, 30)
    q[3, 0] = 1e-3
    phase = ["approach"] * 10 + ["process"] * 10 + ["retract"] * 10
    res = _check_clearance(_program(q, phase))
    assert res.ok and res.summary["clearance"].checked == 10
    assert "of 10 process samples" in res.summary["clearance"].note
    q[13, 0] = 1e-3
    res = _check_clearance(_program(q, phase))
    assert [(v.kind, v.sample) for v in res.violations] == [("clearance", 13)]


def test_every_k_th_process_row_and_the_last_are_checked():
    """1001 process rows, 500 samples: k = 3, rows 0, 3, …, 999 and the last (1000)."""
    q = _at(20.0, 1001)
    res = _check_clearance(_program(q))
    assert res.summary["clearance"].checked == 334 + 1
    assert "(k = 3)" in res.summary["clearance"].note
    q[1000, 0] = 1e-3  # only the last row is close: the last is always checked
    res = _check_clearance(_program(q))
    assert [(v.kind, v.sample) for v in res.violations] == [("clearance", 1000)]
    q[1000, 0] = 20e-3
    q[999, 0] = 1e-3  # a picked row
    assert [v.sample for v in _check_clearance(_program(q)).violations] == [999]


def test_the_last_row_is_not_checked_twice():
    """1000 rows, k = 2: the last row (999) is not a multiple of k; 1001 rows: it is (1000)."""
    assert _check_clearance(_program(_at(20.0, 1000))).summary["clearance"].checked == 500 + 1
    assert _check_clearance(_program(_at(20.0, 999))).summary["clearance"].checked == 500


def test_a_sample_count_below_one_checks_the_first_and_last_rows():
    q = _at(20.0, 100)
    res = _check_clearance(_program(q), samples=0)
    assert res.summary["clearance"].checked == 2 and "(k = 100)" in res.summary["clearance"].note
    res = _check_clearance(_program(q), samples=1)
    assert res.summary["clearance"].checked == 2


def test_a_program_without_process_rows_checks_the_waypoints_only():
    res = _check_clearance(_program(_at(1.0, 5), "approach"), qr_wp=_at(20.0, 2))
    assert res.ok and res.summary["clearance"].checked == 2
    assert "of 0 process samples (k = 1)" in res.summary["clearance"].note
    # nothing checked at all: the summary's least clearance is the influence distance, not ∞
    res = _check_clearance(_program(_at(1.0, 5), "approach"))
    assert res.ok and res.summary["clearance"].checked == 0
    assert res.summary["clearance"].worst == pytest.approx(RHO * 1e3)


def test_a_program_of_other_joints_checks_the_waypoints_only():
    from trajgen.jobfiles.reader import Program

    prog = Program(np.arange(5) / RATE, np.zeros((5, 3)), ["a", "b", "c"], np.array(["process"] * 5),
                   list(range(4, 9)), RATE)
    res = _check_clearance(prog, qr_wp=_at(20.0, 2))
    assert res.ok and res.summary["clearance"].checked == 2


def test_no_scene_no_clearance_check():
    res = _result()
    clearance.check(_clearance_setup(scene=False), _program(_at(0.0)), None, res)
    assert res.ok and res.summary["clearance"].checked == 0
    assert res.summary["clearance"].note == "no collision scene in the cell"


# --- joint limits ---------------------------------------------------------------------------

V = np.array([1.0, 2.0])  # rad/s
A = np.array([10.0, 20.0])  # rad/s²
J = np.array([100.0, 200.0])  # rad/s³


def _limits_setup(jerk=True, acceleration=A):
    return SimpleNamespace(
        robot=SimpleNamespace(
            n=2,
            joint_names=["J1", "J2"],
            lower=np.array([-1.0, -2.0]),
            upper=np.array([1.0, 2.0]),
            velocity=V,
            acceleration=np.asarray(acceleration, dtype=float),
            jerk=J if jerk else None,
        )
    )


def _check_limits(prog, **kw) -> VerifyResult:
    res = _result()
    limits.check(_limits_setup(**kw), prog, res)
    return res


def _kinds(res: VerifyResult) -> set[str]:
    return {v.kind for v in res.violations}


def _ramp(v: float, m: int = 100) -> np.ndarray:
    """J1 at constant velocity v (rad/s) from −0.1 rad, J2 still."""
    q = np.zeros((m, 2))
    q[:, 0] = -0.1 + v * np.arange(m) / RATE
    return q


def test_a_program_within_its_limits_passes():
    t = np.arange(200) / RATE
    q = np.c_[0.2 * np.sin(2 * t), 0.3 * np.cos(3 * t)]
    phase = ["approach"] * 50 + ["process"] * 100 + ["retract"] * 50
    res = _check_limits(_program(q, phase))
    assert res.ok, [str(v) for v in res.violations]
    s = res.summary
    assert s["position"].checked == q.size and s["position"].unit == "deg"
    assert s["position"].limit == pytest.approx(0.0) and s["position"].note == "smallest joint margin"
    assert all(s[k].unit == "" for k in ("velocity", "acceleration", "jerk"))
    assert "rounding allowance" in s["velocity"].note and "ε_q = 5e-09 rad" in s["velocity"].note
    # smallest margin: J1 at 0.2 rad from its ±1 rad limit at most
    assert s["position"].worst == pytest.approx(math.degrees(1.0 - np.max(np.abs(q[:, 0]))), abs=1e-6)
    assert s["velocity"].checked == 199 * 2 and s["acceleration"].checked == 198 * 2
    # J2's peak velocity 0.9 rad/s of its 2 rad/s, J1's 0.4 of 1: ratio ≈ 0.45
    assert s["velocity"].worst == pytest.approx(0.45, abs=0.01)
    assert s["velocity"].limit == pytest.approx(1 + 1e-4) and s["acceleration"].limit == pytest.approx(1 + 1e-3)
    assert s["acceleration"].worst == pytest.approx(2.7 / 20.0, abs=0.01)
    assert s["jerk"].checked == (47 + 47) * 2 and s["jerk"].limit == pytest.approx(1 + 1e-3)
    assert s["jerk"].worst == pytest.approx(8.1 / 200.0, abs=0.01)
    assert s["jerk"].note == "jerk over approach/retract (ruckig) only"


def test_a_row_past_a_joint_limit_is_named():
    q = _ramp(0.0)
    q[40, 1] = 2.01
    q[60, 0] = -1.02
    q[61, 0] = -1.0  # at the limit: allowed
    prog = _program(q)
    res = _check_limits(prog)
    pos = res.by_kind("position")
    assert [(v.where, v.sample, v.line) for v in pos] == [("J2", 40, prog.lines[40]), ("J1", 60, prog.lines[60])]
    assert pos[0].value == pytest.approx(2.01) and pos[0].limit == pytest.approx(2.0) and pos[0].unit == "rad"
    assert all(v.file == "program.csv" for v in res.violations)
    assert "J2 position value 2.01 rad beyond 2 rad" in pos[0].message and "row" not in pos[0].message
    assert res.summary["position"].violations == 2
    assert res.summary["position"].worst == pytest.approx(math.degrees(-0.02), abs=1e-6)


def test_a_single_row_past_its_limit_is_refused():
    res = _check_limits(_program([[1.5, 0.0]]))
    assert _kinds(res) == {"position"} and res.summary["velocity"].checked == 0
    assert res.summary["velocity"].worst == 0.0 and res.summary["acceleration"].worst == 0.0


def test_two_rows_too_far_apart_are_refused_on_velocity():
    """One finite difference: its ratio is the summary's."""
    res = _check_limits(_program(_ramp(1.01, 2)))
    assert _kinds(res) == {"velocity"} and res.summary["velocity"].worst == pytest.approx(1.01, rel=1e-4)


def test_a_one_joint_program_is_checked_too():
    """A single axis, two rows: one finite difference, beyond v_max."""
    from trajgen.jobfiles.reader import Program

    setup = _limits_setup()
    r = setup.robot
    r.n, r.joint_names, r.lower, r.upper = 1, ["J1"], r.lower[:1], r.upper[:1]
    r.velocity, r.acceleration, r.jerk = V[:1], A[:1], J[:1]
    prog = Program(np.arange(2) / RATE, _ramp(1.01, 2)[:, :1], ["J1"], np.array(["process"] * 2), [4, 5], RATE)
    res = _result()
    limits.check(setup, prog, res)
    assert {v.kind for v in res.violations} == {"velocity"}
    assert res.summary["velocity"].worst == pytest.approx(1.01, rel=1e-4)


def test_a_program_at_its_limits_printed_with_8_decimals_passes():
    """program.csv's rounding (ε_q = 0.5e-8 rad) makes the finite differences of a program at
    its limit (+ the relative allowance) exceed it by up to 2ε_q/Δt (velocity) and 8ε_q/Δt³
    (jerk): allowed."""
    q = _ramp(1.0 + 1e-4, 200)
    q[100, 0] -= 0.45e-8  # printed 0.45e-8 low, the next row 0.45e-8 high: Δq/Δt 2.25e-6 rad/s over
    q[101, 0] += 0.45e-8
    assert _check_limits(_program(q)).ok
    q = np.round(_cubic(100.1, 21), 8)
    assert _check_limits(_program(q, "retract"), acceleration=[100.0, 200.0]).ok


def test_velocity_beyond_the_allowance_is_refused_and_within_it_passes():
    """The allowance over v_max is 1e-4·v_max (the retimer's own): 1.00005·v_max passes,
    1.001·v_max does not."""
    assert _check_limits(_program(_ramp(1.00005))).ok
    res = _check_limits(_program(_ramp(1.001)))
    assert _kinds(res) == {"velocity"}
    v = res.by_kind("velocity")[0]
    assert v.where == "J1" and v.unit == "rad/s" and v.limit == pytest.approx(1.0001)
    assert v.value == pytest.approx(1.001, rel=1e-6) and "rows 0–1" in v.message
    assert res.summary["velocity"].worst == pytest.approx(1.001, rel=1e-4)
    assert res.summary["velocity"].violations == len(res.by_kind("velocity"))


def _parabola(a: float, m: int = 21) -> np.ndarray:
    t = np.arange(m) / RATE
    return np.c_[0.5 * a * t**2, np.zeros(m)]


def test_acceleration_beyond_the_allowance_is_refused_and_within_it_passes():
    """The allowance over a_max is 1e-3·a_max: 1.0005·a_max passes, 1.01·a_max does not."""
    assert _check_limits(_program(_parabola(10.005))).ok
    res = _check_limits(_program(_parabola(10.1)))
    assert _kinds(res) == {"acceleration"}
    v = res.by_kind("acceleration")[0]
    assert v.limit == pytest.approx(10.01) and v.unit == "rad/s²" and "rows 0–2" in v.message
    assert res.summary["acceleration"].worst == pytest.approx(1.01, rel=1e-3)


def _cubic(j: float, m: int) -> np.ndarray:
    t = np.arange(m) / RATE
    return np.c_[j * t**3 / 6.0, np.zeros(m)]


def test_jerk_is_checked_over_the_approach_and_retract_only():
    """A jerk of 1.01·j_max: refused in the approach or the retract, allowed in the process
    (TOPP-RA's stretch has no jerk bound)."""
    q = _cubic(101.0, 21)
    for phase in ("approach", "retract"):
        res = _check_limits(_program(q, phase), acceleration=[100.0, 200.0])
        assert _kinds(res) == {"jerk"}, phase
        assert res.by_kind("jerk")[0].unit == "rad/s³" and "rows 0–3" in res.by_kind("jerk")[0].message
        # (|d³q| − the rounding allowance 1e-6 + ε_q·Σ|w| = 0.625 rad/s³) / j_max
        assert res.summary["jerk"].worst == pytest.approx((101.0 - 0.625) / 100.0, abs=1e-3)
        assert res.by_kind("jerk")[0].where == "J1" and res.by_kind("jerk")[0].file == "program.csv"
    assert _check_limits(_program(q, "process"), acceleration=[100.0, 200.0]).ok
    # within j_max·(1 + 1e-3) once the rounding allowance is taken off: allowed
    assert _check_limits(_program(_cubic(100.6, 21), "retract"), acceleration=[100.0, 200.0]).ok


def test_a_jerk_violation_names_its_own_row():
    """The retract starts at row 20: the violation's row and line are the program's, not the
    stretch's."""
    q = np.zeros((41, 2))
    q[20:] = _cubic(150.0, 21)
    prog = _program(q, ["process"] * 20 + ["retract"] * 21)
    res = _check_limits(prog, acceleration=[100.0, 200.0])
    jerk = res.by_kind("jerk")
    assert jerk and all(20 <= v.sample <= 37 for v in jerk)
    assert all(v.line == prog.lines[v.sample] for v in jerk)
    assert res.summary["jerk"].violations == len(jerk)


def test_a_stretch_of_four_rows_is_checked_for_jerk():
    """Four rows are the shortest stretch with a third difference."""
    q = np.zeros((24, 2))
    q[20:] = _cubic(150.0, 4)
    prog = _program(q, ["process"] * 20 + ["retract"] * 4)
    res = _check_limits(prog, acceleration=[1e4, 1e4])
    assert _kinds(res) == {"jerk"} and res.summary["jerk"].checked == 2


def test_jerk_is_not_checked_where_the_cell_does_not_limit_it():
    res = _check_limits(_program(_cubic(300.0, 21), "approach"), jerk=False, acceleration=[1e4, 1e4])
    assert res.ok
    assert res.summary["jerk"].checked == 0 and res.summary["jerk"].worst is None
    assert res.summary["jerk"].limit is None and res.summary["jerk"].note == "jerk not limited by the cell"


def test_each_phase_is_its_own_jerk_stretch():
    """An approach straight into a retract: two stretches of 10 rows (7 windows each), no third
    difference across the change."""
    q = _ramp(0.0, 20)
    res = _check_limits(_program(q, ["approach"] * 10 + ["retract"] * 10))
    assert res.summary["jerk"].checked == (7 + 7) * 2
    res = _check_limits(_program(q, ["approach"] * 10 + ["process"] * 2 + ["approach"] * 8))
    assert res.summary["jerk"].checked == (7 + 5) * 2
    res = _check_limits(_program(q, ["approach"] * 3 + ["process"] * 17))
    assert res.summary["jerk"].checked == 0  # three rows: no third difference


def test_a_short_stretch_does_not_end_the_jerk_check():
    """An approach too short for a third difference, then a retract beyond j_max: refused."""
    q = np.zeros((44, 2))
    q[23:] = _cubic(150.0, 21)
    prog = _program(q, ["approach"] * 3 + ["process"] * 20 + ["retract"] * 21)
    res = _check_limits(prog, acceleration=[100.0, 200.0])
    assert _kinds(res) == {"jerk"}


def test_times_that_do_not_increase_skip_the_limits():
    """The time_step check names the rows; the limits are not computed on them."""
    q = _ramp(0.0, 3)
    q[1, 0] = 5.0
    res = _check_limits(_program(q, t=np.array([0.0, 0.004, 0.004])))
    assert res.ok and res.summary["limits"].note.startswith("skipped")
    res = _check_limits(_program(q[:2], t=np.array([0.004, 0.0])))
    assert res.ok and "limits" in res.summary


def test_a_program_of_other_joints_is_left_to_the_joint_names_check():
    from trajgen.jobfiles.reader import Program

    prog = Program(np.arange(5) / RATE, np.full((5, 3), 9.0), ["a", "b", "c"], np.array(["process"] * 5),
                   list(range(4, 9)), RATE)
    res = _check_limits(prog)
    assert res.ok and "position" not in res.summary
