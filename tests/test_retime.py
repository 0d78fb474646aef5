"""TOPP-RA process stretch: limits hold at every sample, the feed cap holds, position limits too."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import toppra

from trajgen.retime.toppra_stretch import _knots_inside_limits, retime_process


def test_samples_respect_velocity_acceleration_and_feed():
    rng = np.random.default_rng(4)
    s = np.linspace(0.0, 0.3, 60)
    q = np.cumsum(rng.normal(0, 0.01, (60, 3)), axis=0)
    vmax, amax = np.array([0.5, 0.7, 1.0]), np.array([2.0, 3.0, 4.0])
    t = retime_process(s, q, vmax, amax, 0.04, 250)
    assert np.all(np.abs(t.qd) <= vmax * (1 + 1e-4) + 1e-6)
    assert np.all(np.abs(t.qdd) <= amax * (1 + 1e-3) + 1e-6)
    assert np.all(t.sd <= 0.04 * (1 + 1e-4) + 1e-9)
    np.testing.assert_allclose(np.diff(t.t), 1 / 250)
    assert t.sd[0] == 0.0 and abs(t.sd[-1]) < 1e-9  # starts and ends at rest
    np.testing.assert_allclose(t.q[0], q[0], atol=1e-9)
    np.testing.assert_allclose(t.q[-1], q[-1], atol=1e-9)


def test_position_limits_hold_between_waypoints():
    """A joint that turns just inside its limit: the plain cubic spline overshoots; with the
    extra knots it stays inside, and the waypoints are still knots."""
    s = np.linspace(0.0, 0.1, 11)
    q = np.column_stack([np.r_[0.0, 0.5, 0.9, 0.999, 0.999, 0.999, 0.9, 0.5, 0.0, -0.2, -0.3], np.linspace(0, 1, 11)])
    lower, upper = np.array([-1.0, -2.0]), np.array([1.0, 2.0])
    spline = toppra.SplineInterpolator(s, q)
    fine = np.linspace(0, 0.1, 2001)
    assert spline(fine)[:, 0].max() > 1.0  # the premise: the C² spline leaves the limit
    s_k, q_k = _knots_inside_limits(s, q, lower, upper)
    assert len(s_k) > len(s) and set(s).issubset(set(s_k))
    assert toppra.SplineInterpolator(s_k, q_k)(fine)[:, 0].max() <= 1.0
    t = retime_process(s, q, np.array([1.0, 1.0]), np.array([5.0, 5.0]), 0.05, 250, lower=lower, upper=upper)
    assert np.all(t.q <= upper) and np.all(t.q >= lower)


def test_a_refined_stretch_keeps_the_sampled_limits():
    """The retiming inputs of a real job (seed 26's case 59: an IRB 1600 rolling a toe raster, 339
    waypoints, 73 knots between them) whose program verify refused for a clearance lost between
    waypoints 319 and 326, so the job asked for shape-keeping knots there. The denser knots bend
    the spline faster than the uniform TOPP-RA grid resolved: every attempt's samples then broke
    the 6th joint's acceleration limit and the job failed on a path that had converged. With the refined
    knots on the grid the retiming passes, and every sample keeps every limit."""
    d = np.load(Path(__file__).parent / "data" / "retime" / "irb1600_roller_toe_refined.npz")
    timing = retime_process(
        d["s_wp"], d["q_wp"], d["vmax"], d["amax"], float(d["feed"][0]), float(d["rate_hz"]),
        lower=d["lower"], upper=d["upper"], between=(d["between_s"], d["between_q"]),
        refine=[tuple(r) for r in d["refine"]],
    )
    assert np.all(np.abs(timing.qdd) <= d["amax"] * (1 + 1e-3) + 1e-6)
    assert np.all(np.abs(timing.qd) <= d["vmax"] * (1 + 1e-4) + 1e-6)
    assert np.all(timing.q >= d["lower"] - 1e-9) and np.all(timing.q <= d["upper"] + 1e-9)
