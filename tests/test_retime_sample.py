"""The retimer's vectorised evaluation of TOPP-RA's trajectory equals toppra's own, to the bit."""

from __future__ import annotations

import numpy as np
import pytest
import toppra
import toppra.algorithm as algo
import toppra.constraint as constraint

from trajgen.retime.toppra_stretch import _params, _sample, retime_process


def _trajectory(seed: int):
    rng = np.random.default_rng(seed)
    n, m = 6, 40
    s = np.cumsum(rng.uniform(0.002, 0.01, m))
    s -= s[0]
    q = np.cumsum(rng.normal(0.0, 0.02, (m, n)), axis=0)
    path = toppra.SplineInterpolator(s, np.column_stack([q, s]))
    v = np.append(rng.uniform(1.0, 2.0, n), 0.05)
    a = np.append(rng.uniform(2.0, 4.0, n), 50.0)
    inst = algo.TOPPRA([constraint.JointVelocityConstraint(np.column_stack([-v, v])),
                        constraint.JointAccelerationConstraint(np.column_stack([-a, a]))],
                       path, gridpoints=np.linspace(0.0, s[-1], 300), parametrizer="ParametrizeConstAccel")
    traj = inst.compute_trajectory(0.0, 0.0)
    assert traj is not None
    return traj


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_sample_is_toppras_evaluation_bit_for_bit(seed):
    traj = _trajectory(seed)
    T = float(traj.duration)
    rng = np.random.default_rng(seed)
    ts = np.concatenate([np.arange(0.0, T, 0.004), np.minimum(np.arange(0.0, T + 0.1, 0.004), T),
                         rng.uniform(0.0, T, 2000), [0.0, T]])
    assert _params(traj, ts) is not None  # the fast path is the one taken
    got = _sample(traj, ts, (1, 2, 0))
    for k, g in zip((1, 2, 0), got, strict=True):
        want = traj(ts, k)
        assert g.dtype == want.dtype and g.shape == want.shape
        assert g.tobytes() == want.tobytes()


def test_retime_process_is_unchanged_by_the_fast_evaluation(monkeypatch):
    """The whole retiming with toppra's own evaluation (the fast path switched off) gives the same bits."""
    rng = np.random.default_rng(9)
    m, n = 30, 6
    s = np.cumsum(rng.uniform(0.003, 0.008, m))
    s -= s[0]
    q = np.cumsum(rng.normal(0.0, 0.03, (m, n)), axis=0)
    vmax, amax = np.full(n, 1.5), np.full(n, 3.0)
    fast = retime_process(s, q, vmax, amax, 0.05, 250.0)
    monkeypatch.setattr("trajgen.retime.toppra_stretch._params", lambda traj, ts: None)
    slow = retime_process(s, q, vmax, amax, 0.05, 250.0)
    for name in ("t", "q", "qd", "qdd", "s", "sd", "waypoint_times"):
        assert getattr(fast, name).tobytes() == getattr(slow, name).tobytes(), name
    assert (fast.duration, fast.feed_share, fast.attempts, fast.scale) == (
        slow.duration, slow.feed_share, slow.attempts, slow.scale)
