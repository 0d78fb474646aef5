"""Shape-keeping knots where the retiming's C² spline rings (retime._refined_knots), and the job's
refinement rounds when its own check of the written program finds the clearance lost between
waypoints (trajgen.job.knots.ringing_stretches)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import trajgen.job as job
from trajgen.job import JobRequest, run_job
from trajgen.job.knots import ringing_stretches
from trajgen.retime.toppra_stretch import REFINE_PIECES, _refined_knots, retime_process
from trajgen.verify import verify_job
from trajgen.verify.result import VerifyResult, VerifyViolation

from .conftest import CELLS, SAMPLES, head_of_path

# a wrist joint that steps 0.35° per waypoint and 3.6° across one interval (a recovery's re-seed
# in the middle of a stretch): the shape of the suite's seed-16 UR5 case
N, KINK = 40, 20
S = np.arange(N) * 1.5e-3
Q = np.zeros((N, 6))
_d = np.full(N - 1, math.radians(0.35))
_d[KINK] = math.radians(3.6)
Q[1:, 5] = np.cumsum(_d)
Q[:, 0] = np.linspace(0.0, 0.2, N)
VMAX, AMAX = np.full(6, 2.0), np.full(6, 10.0)


def _off_line_deg(timing, lo: int, hi: int) -> float:
    """Largest distance (deg) of the program's joint 6 from the waypoints' piecewise-linear motion
    between waypoints lo and hi."""
    inside = (timing.s > S[lo]) & (timing.s < S[hi])
    line = np.interp(timing.s[inside], S, Q[:, 5])
    return math.degrees(float(np.abs(timing.q[inside, 5] - line).max()))


def test_refined_knots_split_only_the_stretch_and_stay_between_neighbours():
    X = np.column_stack([Q, S])
    s_k, X_k = _refined_knots(S, X, [(S[17], S[24])])
    assert len(s_k) == N + 7 * (REFINE_PIECES - 1)  # intervals 17..23, each split in REFINE_PIECES
    assert np.all(np.diff(s_k) > 0)
    for s, x in zip(S, X, strict=True):  # the waypoints are kept exactly
        assert np.array_equal(X_k[np.searchsorted(s_k, s)], x)
    j = np.searchsorted(S, s_k, side="right") - 1
    new = ~np.isin(s_k, S)
    lo, hi = np.minimum(X[j[new]], X[j[new] + 1]), np.maximum(X[j[new]], X[j[new] + 1])
    assert np.all(X_k[new] >= lo - 1e-15) and np.all(X_k[new] <= hi + 1e-15)  # shape-preserving
    assert _refined_knots(S, X, [])[0] is S  # nothing asked: the same knots


def test_refinement_stops_the_spline_ringing_before_and_after_an_abrupt_step():
    plain = retime_process(S, Q, VMAX, AMAX, 0.05, 250.0)
    refined = retime_process(S, Q, VMAX, AMAX, 0.05, 250.0, refine=[(S[KINK - 3], S[KINK + 4])])
    # two intervals before and after the step the plain spline leaves the waypoints' motion by
    # ~0.09° and runs backwards; the refined one keeps to it
    for lo, hi in ((KINK - 4, KINK - 1), (KINK + 2, KINK + 6)):
        assert _off_line_deg(plain, lo, hi) > 0.05
        assert _off_line_deg(refined, lo, hi) < 0.01 * _off_line_deg(plain, lo, hi) + 1e-3
    def least_step(t) -> float:
        inside = (t.s > S[KINK - 6]) & (t.s < S[KINK + 6])
        return float(np.diff(t.q[inside, 5]).min())

    assert least_step(plain) < 0.0 <= least_step(refined)
    for t in (plain, refined):  # the waypoints are met either way (to the 4 ms sampling)
        assert np.abs(np.interp(S, t.s, t.q[:, 5]) - Q[:, 5]).max() < math.radians(0.02)


def _result(violations: list[VerifyViolation]) -> VerifyResult:
    r = VerifyResult(None)
    r.waypoint_times = np.arange(10, dtype=float)  # waypoint i met at t = i s
    r.sample_times = np.arange(0.0, 12.0, 0.5)  # program rows every 0.5 s (process from row 0 to 18)
    r.violations = violations
    return r


def _clearance(sample: int | None = None, waypoint: int | None = None, kind: str = "clearance") -> VerifyViolation:
    file = "program.csv" if sample is not None else None
    return VerifyViolation(kind, "distance 4.6 mm < clearance_min 5 mm", file=file, sample=sample,
                           waypoint=waypoint, where="a|b", value=4.6, limit=5.0, unit="mm")


def test_ringing_stretches_are_the_clearance_findings_between_waypoints():
    s_mm = np.arange(10) * 2.0
    # rows 9 (t 4.5 s, between waypoints 4 and 5) and 10 (t 5.0: waypoint 5's interval on)
    got = ringing_stretches(_result([_clearance(9), _clearance(10), _clearance(11, kind="collision")]), s_mm, 2)
    assert got == [(2e-3 * 2, 2e-3 * 7, 4), (2e-3 * 3, 2e-3 * 8, 5)]
    assert ringing_stretches(_result([_clearance(1)]), s_mm, 3) == [(0.0, 2e-3 * 4, 0)]  # clamped at the ends


@pytest.mark.parametrize(
    "found",
    [
        [_clearance(waypoint=4)],  # at a waypoint: the integrated motion's, not the spline's
        [_clearance(9), _clearance(21)],  # one in the retract (t 10.5 s > the last waypoint's 9 s)
        [_clearance(9), VerifyViolation("velocity", "too fast", file="program.csv", sample=9)],
        [],
    ],
)
def test_findings_the_spline_did_not_cause_are_not_refined(found):
    assert ringing_stretches(_result(found), np.arange(10) * 2.0, 3) is None


@pytest.fixture(scope="module")
def head(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("refine")
    return tmp, head_of_path(tmp, SAMPLES / "reference_last" / "roughing.csv", 60)


def _spied(monkeypatch, inject_rounds: int, sample_at: float = 0.5):
    """The job's verify with a clearance finding injected at the process row at ``sample_at`` of
    the process time, in the first ``inject_rounds`` calls; the refine stretches each retime got."""
    calls: list[VerifyResult] = []
    asked: list[list] = []
    import trajgen.retime.toppra_stretch as ts

    real_retime = ts.retime_process

    def retime(*a, **kw):
        asked.append(list(kw.get("refine") or []))
        return real_retime(*a, **kw)

    def verify(out, setup):
        r = verify_job(out, setup)
        if len(calls) < inject_rounds:
            t0, t1 = r.waypoint_times[0], r.waypoint_times[-1]
            row = int(np.searchsorted(r.sample_times, t0 + sample_at * (t1 - t0)))
            r.violations.append(_clearance(row))
        calls.append(r)
        return r

    monkeypatch.setattr(ts, "retime_process", retime)
    monkeypatch.setattr(job, "verify_job", verify)
    return calls, asked


def test_the_job_refines_the_stretch_its_check_found_and_then_passes(head, monkeypatch):
    tmp, path = head
    calls, asked = _spied(monkeypatch, inject_rounds=1)
    res = run_job(JobRequest(CELLS / "pa10_roughing.yaml", path, tmp / "one", report_html=False))
    assert res.status == "ok", res.message
    assert len(calls) == 2 and calls[-1].ok
    assert asked[0] == [] and len(asked[1]) == 1
    lo, hi = asked[1][0]
    refine = [a for a in res.report["adaptations"] if a["event"] == "refine_knots"]
    assert len(refine) == 1
    j = refine[0]["waypoint"]
    s = np.asarray(calls[-1].s_mm)
    assert lo == pytest.approx(1e-3 * s[j - job.REFINE_REACH])
    assert hi == pytest.approx(1e-3 * s[j + 1 + job.REFINE_REACH])
    assert refine[0]["s_mm"] == pytest.approx(s[j])
    # the folder holds the refined program's files only, each listed in report.json
    files = sorted(p.name for p in (tmp / "one").iterdir() if p.name.startswith("program"))
    assert files and set(files) <= set(res.report["outputs"])


def test_a_finding_refinement_does_not_mend_fails_the_job_after_the_last_round(head, monkeypatch):
    tmp, path = head
    calls, asked = _spied(monkeypatch, inject_rounds=99)
    res = run_job(JobRequest(CELLS / "pa10_roughing.yaml", path, tmp / "always", report_html=False))
    assert res.status == "not_converged" and res.exit_code == 3
    assert len(calls) == job.REFINE_ROUNDS + 1
    # each round widens the stretch around the same finding
    widths = [hi - lo for lo, hi in (r[-1] for r in asked[1:])]
    assert widths == sorted(widths) and widths[0] < widths[-1]
    assert [f["check"] for f in res.report["failures"]] == ["clearance"]
    assert not (tmp / "always" / "program.csv").exists()
