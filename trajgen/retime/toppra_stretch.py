"""Time-optimal retiming of the process stretch with TOPP-RA (DESIGN.md §5).

The geometric path is a cubic spline q(s) through the robot-joint waypoints (with extra
knots where it would otherwise leave a position limit between waypoints, and in the stretches
the caller asks to have refined, :func:`_refined_knots`),
parameterised by s, the contact point's arc length on the shoe (m). Virtual joints carry
no motor and are left out. Constraints:

* joint velocity |q̇_j| ≤ v_j and acceleration |q̈_j| ≤ a_j;
* the process feed speed as an upper bound on ṡ (the contact point moves at most at
  ``feed_speed`` or the per-point ``speed`` column). It enters TOPP-RA as one more path
  coordinate equal to s itself, with velocity limit v_feed(s): |ds/dt| ≤ v_feed.

``ParametrizeConstAccel`` on dense gridpoints (several times the waypoint count, as
toppra advises). The stretch starts and ends at rest. Because a spline can overshoot
between gridpoints, every sample is checked against the limits afterwards; on a
violation the limits are scaled down (and the grid refined) and TOPP-RA is run again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import toppra
import toppra.algorithm as algo
import toppra.constraint as constraint
from scipy.interpolate import PchipInterpolator

from trajgen.errors import NotConvergedError
from trajgen.failures import Failure, FailureKind, Quantity
from trajgen.model.bounds import MAX_PROGRAM_SAMPLES

_CHUNK = 200_000  # grid points evaluated at once when locating the waypoints in time

toppra.setup_logging("WARNING")


def _params(traj, ts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(s, ṡ, s̈) at the times ``ts`` of a ``ParametrizeConstAccel``: its ``_eval_params`` without
    its Python loop over the samples (the same float64 operations per sample, in the same order;
    dt² by libm's ``pow`` as its scalar ``dt ** 2``, not numpy's array square, which may differ in
    the last bit). None when ``traj`` is not one (a toppra that stores its state otherwise)."""
    try:
        p_ts, p_us, p_ss, p_v = traj._ts, traj._us, traj._ss, traj._velocities
    except AttributeError:
        return None
    if not isinstance(traj, toppra.parametrizer.ParametrizeConstAccel) or p_ts is None or p_us is None:
        return None
    idx = np.searchsorted(p_ts, ts, side="right") - 1
    idx[idx == len(p_us)] -= 1
    dt = ts - p_ts[idx]
    us = p_us[idx]
    v = p_v[idx]
    vs = v + dt * us
    pw = math.pow
    dt2 = np.array([pw(x, 2.0) for x in dt.tolist()], dtype=float)
    ss = p_ss[idx] + dt * v + 0.5 * dt2 * us
    return ss, vs, us


def _sample(traj, ts: np.ndarray, orders: tuple[int, ...]) -> list[np.ndarray]:
    """``[traj(ts, k) for k in orders]``, to the bit, with the parameterisation evaluated once
    (:func:`_params`) and the path's first derivative shared by orders 1 and 2."""
    ts = np.asarray(ts, dtype=float)
    par = _params(traj, ts) if ts.ndim == 1 else None
    if par is None:
        return [traj(ts, k) for k in orders]
    ss, vs, us = par
    path = traj._path
    d1 = path(ss, 1) if any(k in (1, 2) for k in orders) else None
    out = []
    for k in orders:
        if k == 0:
            out.append(path(ss))
        elif k == 1:
            out.append(np.multiply(d1, vs[:, np.newaxis]))
        elif k == 2:
            out.append(np.multiply(path(ss, 2), vs[:, np.newaxis] ** 2) + np.multiply(d1, us[:, np.newaxis]))
        else:
            out.append(traj(ts, k))
    return out


@dataclass
class ProcessTiming:
    """Samples of the retimed process stretch."""

    t: np.ndarray  # (m,) s, uniform 1/rate steps from 0
    q: np.ndarray  # (m, n) rad
    qd: np.ndarray
    qdd: np.ndarray
    s: np.ndarray  # (m,) contact arc length (m)
    sd: np.ndarray  # (m,) contact speed (m/s)
    waypoint_times: np.ndarray  # time at which each waypoint is met
    duration: float
    feed_share: float  # share of the contact path (by length) at ≥ 99 % of the feed cap
    attempts: int
    scale: float  # the limit scale that passed the check (1.0 = the cell's limits)


def _knots_inside_limits(
    s_wp: np.ndarray, X_wp: np.ndarray, lower: np.ndarray, upper: np.ndarray, rounds: int = 6
) -> tuple[np.ndarray, np.ndarray]:
    """Knots for the C² spline that keep it inside the joint position limits.

    A cubic spline through waypoints near a limit can overshoot it between them. Where it
    does, the segment gets a midpoint knot taken from the shape-preserving PCHIP through the
    current knots (PCHIP stays within its neighbouring values), and the spline is rebuilt;
    a few rounds pull the spline inside. The waypoints themselves are kept exactly.
    """
    n = len(lower)
    s_k, X_k = s_wp, X_wp
    for _ in range(rounds):
        spline = toppra.SplineInterpolator(s_k, X_k)
        fine = np.linspace(s_k[0], s_k[-1], max(20 * len(s_k), 2000))
        q = spline(fine)[:, :n]
        bad = np.any((q < lower - 1e-9) | (q > upper + 1e-9), axis=1)
        if not bad.any():
            break
        seg = np.unique(np.clip(np.searchsorted(s_k, fine[bad]) - 1, 0, len(s_k) - 2))
        mids = 0.5 * (s_k[seg] + s_k[seg + 1])
        X_mid = PchipInterpolator(s_k, X_k, axis=0)(mids)
        order = np.argsort(np.concatenate([s_k, mids]), kind="stable")
        s_k = np.concatenate([s_k, mids])[order]
        X_k = np.vstack([X_k, X_mid])[order]
    return s_k, X_k


#: Pieces into which :func:`_refined_knots` splits each knot interval of a refined stretch.
REFINE_PIECES = 4


def _refined_knots(
    s_k: np.ndarray, X_k: np.ndarray, stretches: list[tuple[float, float]], pieces: int = REFINE_PIECES
) -> tuple[np.ndarray, np.ndarray]:
    """Knots that keep the C² spline from ringing in the given stretches (s ranges, m).

    A cubic spline through a sequence whose steps change abruptly (a joint that steps 3.6° between
    two waypoints where its neighbours step 0.35°) overshoots on both sides, for a couple of
    intervals: the program then leaves the waypoints' motion where nothing demanded it (and a
    clearance held at the waypoints is lost between them). Inside the stretches every knot
    interval is split into ``pieces`` by points of the shape-preserving PCHIP through the
    knots, which stays between its neighbouring values and follows the waypoints' motion; the
    spline through the denser knots keeps to that shape. The knots themselves are kept.
    """
    if not stretches:
        return s_k, X_k
    inside = np.zeros(len(s_k) - 1, dtype=bool)
    for lo, hi in stretches:
        inside |= (s_k[1:] > lo) & (s_k[:-1] < hi)
    seg = np.nonzero(inside)[0]
    if not len(seg):
        return s_k, X_k
    t = np.arange(1, pieces) / pieces
    s_new = (s_k[seg, None] + t[None, :] * (s_k[seg + 1] - s_k[seg])[:, None]).ravel()
    X_new = PchipInterpolator(s_k, X_k, axis=0)(s_new)
    order = np.argsort(np.concatenate([s_k, s_new]), kind="stable")
    return np.concatenate([s_k, s_new])[order], np.vstack([X_k, X_new])[order]


def retime_process(
    s_wp: np.ndarray,
    q_wp: np.ndarray,
    vmax: np.ndarray,
    amax: np.ndarray,
    feed_speed: float | np.ndarray,
    rate_hz: float,
    grid_factor: int = 4,
    max_attempts: int = 6,
    lower: np.ndarray | None = None,
    upper: np.ndarray | None = None,
    between: tuple[np.ndarray, np.ndarray] | None = None,
    refine: list[tuple[float, float]] | None = None,
) -> ProcessTiming:
    """Retime the process stretch and sample it at ``rate_hz``.

    Parameters
    ----------
    s_wp:
        Arc length of the contact point at each waypoint (m), strictly increasing.
    q_wp:
        Robot joint values at each waypoint (rad), shape (m, n).
    vmax, amax:
        Joint velocity (rad/s) and acceleration (rad/s²) limits, shape (n,).
    feed_speed:
        The cap on ṡ (m/s): a scalar, or one value per waypoint (interpolated in s).
    rate_hz:
        Controller sample rate.

    lower, upper:
        Joint position limits (rad): where the cubic spline through the waypoints would leave
        them between waypoints, extra knots pull it inside (:func:`_knots_inside_limits`).
    between:
        Extra knots (s (m), q (rad) rows) strictly between waypoints: configurations on the path
        between two waypoints whose joints move far (``trajgen.job.knots.between_knots``), so that the spline
        follows the contact there instead of cutting across in joint space.
    refine:
        Stretches (s from, s to; m) where the spline must not ring: their knot intervals are
        split by shape-preserving points (:func:`_refined_knots`). The job asks for them where
        its check of the written program found the spline off the waypoints' motion.

    Raises
    ------
    NotConvergedError
        With a ``timing`` failure when no parameterisation passes the sampled check.
    """
    s_wp = np.asarray(s_wp, dtype=float)
    q_wp = np.asarray(q_wp, dtype=float)
    n = q_wp.shape[1]
    feed = np.broadcast_to(np.asarray(feed_speed, dtype=float), s_wp.shape).copy()
    s_k, X_k = s_wp, np.column_stack([q_wp, s_wp])
    dense = np.zeros(0)  # extra grid points: the knots between waypoints and the midpoints around them
    if between is not None and len(between[0]):
        sb, qb = np.asarray(between[0], dtype=float), np.asarray(between[1], dtype=float)
        order = np.argsort(np.concatenate([s_k, sb]), kind="stable")
        s_k = np.concatenate([s_k, sb])[order]
        X_k = np.vstack([X_k, np.column_stack([qb, sb])])[order]
        dense = _with_midpoints(s_k, sb)
    n_k = len(s_k)
    s_k, X_k = _refined_knots(s_k, X_k, list(refine or []))
    if len(s_k) > n_k:  # the refined stretches: their knots and midpoints on the grid, as the between knots'
        # (TOPP-RA holds the limits at the grid points; between them the joints' acceleration follows the
        # spline's curvature, which the denser knots change faster than the uniform grid resolves)
        dense = np.concatenate([dense, _with_midpoints(s_k, np.setdiff1d(s_k, np.concatenate([s_wp, dense])))])
    if lower is not None and upper is not None:
        s_k, X_k = _knots_inside_limits(s_k, X_k, np.asarray(lower, float), np.asarray(upper, float))
    path = toppra.SplineInterpolator(s_k, X_k)
    a_feed = 50.0  # m/s² on the contact point: not binding, the joints limit it
    last_violation = ""
    last_ratio = 0.0  # the sampled value over its limit, in the last attempt that broke one
    grid_n = max(grid_factor * len(s_wp), 200)
    for attempt in range(1, max_attempts + 1):
        scale = 0.97 ** (attempt - 1)
        v = vmax * scale
        a = amax * scale
        f = feed  # the feed cap is a process value, not a limit that overshoots: never scaled
        if np.allclose(f, f[0]):
            vlim = np.column_stack([-np.append(v, f[0]), np.append(v, f[0])])
            pc_vel = constraint.JointVelocityConstraint(vlim)
        else:
            vv = np.append(v, 0.0)

            def vlim_func(s, vv=vv, f=f):
                out = np.empty((n + 1, 2))
                top = vv.copy()
                top[-1] = np.interp(s, s_wp, f)
                out[:, 0] = -top
                out[:, 1] = top
                return out

            pc_vel = constraint.JointVelocityConstraintVarying(vlim_func)
        alim = np.column_stack([-np.append(a, a_feed), np.append(a, a_feed)])
        pc_acc = constraint.JointAccelerationConstraint(alim)
        grid = np.unique(np.concatenate([s_wp, dense, np.linspace(s_wp[0], s_wp[-1], grid_n)]))
        inst = algo.TOPPRA(
            [pc_vel, pc_acc], path, gridpoints=grid, parametrizer="ParametrizeConstAccel"
        )
        traj = inst.compute_trajectory(0.0, 0.0)
        if traj is None:
            last_violation, last_ratio = "TOPP-RA found no feasible parameterisation (controllable set empty)", 0.0
            grid_n *= 2
            continue
        duration = float(traj.duration)
        m = int(np.ceil(duration * rate_hz - 1e-9)) + 1 if math.isfinite(duration) else MAX_PROGRAM_SAMPLES + 1
        if m > MAX_PROGRAM_SAMPLES:  # slower than the feed speed allows (build.py checked that bound)
            where = f"the process would take {duration:.3g} s, {m:.3g} samples (at most {MAX_PROGRAM_SAMPLES})"
            raise NotConvergedError(
                f"retiming: {where}",
                [Failure(FailureKind.TIMING, 0, 0.0, float(m), float(MAX_PROGRAM_SAMPLES), Quantity.NUMBER, where)],
            )
        t = np.arange(m) / rate_hz
        te = np.minimum(t, duration)
        Xd, Xdd = _sample(traj, te, (1, 2))
        Xd[t > duration] = 0.0
        Xdd[t > duration] = 0.0
        qd, qdd = Xd[:, :n], Xdd[:, :n]
        tol_v = 1e-6 + 1e-4 * vmax
        tol_a = 1e-6 + 1e-3 * amax
        bad_v = np.abs(qd) > vmax + tol_v
        bad_a = np.abs(qdd) > amax + tol_a
        if bad_v.any() or bad_a.any():
            which, x, lim, unit = ("velocity", qd, vmax, "s") if bad_v.any() else ("acceleration", qdd, amax, "s²")
            row, j = np.argwhere(bad_v if bad_v.any() else bad_a)[0]
            ratio = float(np.abs(x[row, j]) / lim[j])
            last_violation = (
                f"sampled {which} of the {_ordinal(j + 1)} joint exceeds its limit at t = {t[row]:.3f} s: "
                f"{math.degrees(abs(x[row, j])):.4g} deg/{unit} against {math.degrees(lim[j]):.4g} "
                f"(× {ratio:.4f})"
            )
            last_ratio = ratio
            grid_n = int(grid_n * 1.5)
            continue
        (X,) = _sample(traj, te, (0,))  # the positions only for an attempt that passes (a pure function of t)
        q = X[:, :n]
        s = X[:, n]
        sd = Xd[:, n]
        # time at which each waypoint's s is reached: invert the monotone s(t) on a fine grid
        tf = np.linspace(0.0, duration, max(10 * m, 2000))
        # evaluated in chunks (the same points): the whole grid at once would hold 10 m × (n + 1) values
        sf = np.concatenate([_sample(traj, tf[i : i + _CHUNK], (0,))[0][:, n] for i in range(0, len(tf), _CHUNK)])
        sf = np.maximum.accumulate(sf)
        wp_t = np.interp(s_wp, sf, tf)
        wp_t[0], wp_t[-1] = 0.0, duration
        cap = np.interp(s, s_wp, feed)
        ds = np.abs(np.gradient(s))
        at_speed = sd >= 0.99 * cap
        share = float(ds[at_speed].sum() / max(ds.sum(), 1e-12))
        return ProcessTiming(t, q, qd, qdd, s, sd, wp_t, duration, share, attempt, scale)
    raise NotConvergedError(
        f"retiming failed after {max_attempts} attempts: {last_violation}",
        [Failure(FailureKind.TIMING, 0, 0.0, last_ratio, 1.0 if last_ratio else 0.0, Quantity.NUMBER, last_violation)],
    )


def _with_midpoints(s_k: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Grid points for knots ``pts`` of the spline's knots ``s_k``: each, and the midpoints to its
    neighbouring knots (between them the joints' acceleration follows the spline's curvature)."""
    j = np.searchsorted(s_k, pts)
    return np.concatenate([pts, 0.5 * (s_k[j - 1] + pts), 0.5 * (pts + s_k[np.minimum(j + 1, len(s_k) - 1)])])


def _ordinal(k: int) -> str:
    """1st, 2nd, 3rd, 4th … (a joint's place in the chain, whatever its name)."""
    return f"{k}{'th' if 10 <= k % 100 <= 20 else {1: 'st', 2: 'nd', 3: 'rd'}.get(k % 10, 'th')}"
