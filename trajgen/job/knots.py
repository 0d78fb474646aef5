"""Knots of the retiming's spline beyond the waypoints: where the joints move far between two
waypoints (:func:`between_knots`), and where the job's own check of the written program found the
spline ringing between them (:func:`ringing_stretches`, which :func:`trajgen.retime.toppra_stretch.
retime_process` then refines).

The retiming's C² spline runs through the waypoints' configurations. Between two that lie far
apart in joint space it cuts across (the contact leaves the path); where the steps change abruptly
it overshoots, and a clearance the integrator held at the waypoints is lost between them. Both are
mended with knots on the path itself: configurations the closed loop solves between waypoints, and
shape-keeping points in the stretches verify names.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from trajgen.jobfiles.layout import PROGRAM_CSV

if TYPE_CHECKING:
    from trajgen.inputs.build import Setup
    from trajgen.verify.result import VerifyResult


#: Rounds in which the job refines the retiming's knots after its own check of the written program
#: found the clearance lost between waypoints (:func:`ringing_stretches`).
REFINE_ROUNDS = 2
#: Waypoint intervals on each side of such a finding whose knots a round refines (times the round).
REFINE_REACH = 3


def ringing_stretches(check: VerifyResult, s_mm: np.ndarray, reach: int) -> list[tuple[float, float, int]] | None:
    """Where the retiming's spline, not the integrated motion, lost the clearance: (s from, s to
    (m), waypoint) per stretch, or None when refining the spline cannot mend the findings.

    The integrator holds clearance_min at the waypoints; the program's C² spline can ring
    between them where the steps change abruptly, and a process sample there comes closer.
    Every violation must be such a sample (a ``clearance`` or ``collision`` finding at a row of
    program.csv between the first and the last waypoint's time); a finding at a waypoint, in the
    approach or the retract (ruckig's moves), or of any other check is not the spline's, and
    the job fails as before. Each finding in the interval of waypoints j, j + 1 asks for the
    intervals from j − ``reach`` to j + 1 + ``reach``.
    """
    wt, rows_t = check.waypoint_times, check.sample_times  # waypoint and program-row times (s)
    if wt is None or rows_t is None or len(wt) < 2 or not check.violations:
        return None
    found: dict[int, tuple[float, float, int]] = {}
    for v in check.violations:
        if v.kind not in ("clearance", "collision") or v.sample is None or v.file != PROGRAM_CSV:
            return None
        t = float(rows_t[v.sample])
        if not wt[0] < t < wt[-1]:
            return None
        j = int(np.clip(np.searchsorted(wt, t, side="right") - 1, 0, len(wt) - 2))
        lo, hi = max(0, j - reach), min(len(wt) - 1, j + 1 + reach)
        found.setdefault(j, (1e-3 * float(s_mm[lo]), 1e-3 * float(s_mm[hi]), j))
    return [found[j] for j in sorted(found)]


#: A waypoint-to-waypoint joint step (rad) beyond which the retiming gets knots on the path between.
KNOT_STEP = math.radians(5.0)


def between_knots(setup: Setup, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Configurations on the path between waypoints whose robot joints move more than KNOT_STEP.

    The retiming's spline runs through the waypoints' configurations; between two that lie far
    apart in joint space (a raster's connecting move, a pass end) it cuts across, and the
    contact point — the shoe — leaves the path there (a bundled polishing program swung the
    shoe into the roller's motor so). Each such interval gets ⌈step / KNOT_STEP⌉ − 1 knots: the
    closed loop's solution (with the null-space objectives) at the pose interpolated on SE(3),
    A·exp6(t·log6(A⁻¹B)), at s interpolated alike, continued from the previous knot. A knot
    whose solve does not converge is left out. Returns (s in m, q rows).
    """
    integ, n = setup.integrator, setup.robot.n
    tol = integ.settings.tol_position
    s_out: list[float] = []
    q_out: list[np.ndarray] = []
    for i in range(1, len(Q)):
        step = float(np.abs(Q[i, :n] - Q[i - 1, :n]).max())
        if step <= KNOT_STEP:
            continue
        m = math.ceil(step / KNOT_STEP)
        A, B = setup.poses[i - 1], setup.poses[i]
        d = pin.log6(A.actInv(B)).vector
        q = Q[i - 1].copy()
        dq = (Q[i] - Q[i - 1]) / m
        for k in range(1, m):
            t = k / m
            q, ev, _, _ = integ.converge(q + dq, A * pin.exp6(t * d), integ.settings.seed_iterations)
            if ev.position_error > tol:
                q = Q[i - 1] + k * dq
                continue
            s_out.append(1e-3 * float(setup.s_mm[i - 1] + t * (setup.s_mm[i] - setup.s_mm[i - 1])))
            q_out.append(q[:n].copy())
    return np.array(s_out), np.array(q_out).reshape(len(q_out), n)
