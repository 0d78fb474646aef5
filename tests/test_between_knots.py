"""Knots between far-apart waypoints (job.between_knots): the process spline follows the contact
there instead of cutting across in joint space."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from trajgen.inputs.build import build_setup
from trajgen.job import JobRequest
from trajgen.job.knots import KNOT_STEP, between_knots
from trajgen.retime.toppra_stretch import retime_process
from trajgen.solve.plan import plan

from .conftest import head_of_path

ROOT = Path(__file__).resolve().parent.parent
CELL = ROOT / "cells" / "abb_finishing.yaml"
POLISHING = ROOT / "cad_samples" / "reference_last" / "polishing.csv"


def test_knots_lie_on_the_path_and_the_program_passes_them(tmp_path):
    """On the roller polishing's first passes (joints 4 and 6 swing by several degrees between two
    waypoints where the wrist passes near joint 5 = 0 over the toe cap): about one knot per
    KNOT_STEP of the largest joint step, strictly between the waypoints of those intervals only;
    the retimed program passes through every knot, where the spline without them cuts across."""
    setup = build_setup(JobRequest(CELL, head_of_path(tmp_path, POLISHING, 130), tmp_path / "o", tool="roller"))
    res = plan(setup).result
    assert res.converged
    n = setup.robot.n
    Q = res.q
    steps = np.abs(np.diff(Q[:, :n], axis=0)).max(axis=1)
    big = np.nonzero(steps > KNOT_STEP)[0]
    assert len(big) > 0  # the wrist's swings over the toe cap are there
    s_b, q_b = between_knots(setup, Q)
    expected = int(sum(math.ceil(st / KNOT_STEP) - 1 for st in steps[big]))
    assert 0 < len(s_b) <= expected and len(s_b) >= 0.9 * expected
    s_wp = setup.s_mm * 1e-3
    k = np.searchsorted(s_wp, s_b)
    assert np.all(s_wp[k - 1] < s_b) and np.all(s_b < s_wp[k])  # strictly between waypoints
    assert set((k - 1).tolist()) <= set(big.tolist())  # only where the joints move far
    timing = retime_process(s_wp, Q[:, :n], setup.robot.velocity, setup.robot.acceleration, setup.feed_speed,
                            setup.cell.output.rate_hz, lower=setup.robot.lower, upper=setup.robot.upper,
                            between=(s_b, q_b))
    on = []
    for s, q in zip(s_b, q_b, strict=True):
        j = int(np.argmin(np.abs(timing.s - s)))
        on.append(np.abs(timing.q[j] - q).max())
    assert max(on) < math.radians(1.0)
    # without the knots the spline cuts across: farther from the knots' configurations (how far
    # depends on how far the wrist swings here, which the integrator's motion decides)
    plain = retime_process(s_wp, Q[:, :n], setup.robot.velocity, setup.robot.acceleration, setup.feed_speed,
                           setup.cell.output.rate_hz, lower=setup.robot.lower, upper=setup.robot.upper)
    off = [np.abs(plain.q[int(np.argmin(np.abs(plain.s - s)))] - q).max() for s, q in zip(s_b, q_b, strict=True)]
    assert float(np.mean(off)) > 1.3 * float(np.mean(on)) and max(off) > math.radians(0.3)
