"""The job's motion from home to the path and back: approach + process + retract, joined at rest.

The process stretch comes retimed (:mod:`trajgen.retime.toppra_stretch`); the approach and the
retract are jerk-limited moves (ruckig, :func:`trajgen.retime.approach.jerk_limited_move`) through a
lift-off pose off the tool (:func:`lift_off`), and where every such simple move touches something,
around the obstacles by the transfer planner (:mod:`trajgen.solve.transfer`).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from trajgen.errors import NotConvergedError
from trajgen.failures import Failure, FailureKind, Quantity
from trajgen.model.trajectory import JointTrajectory
from trajgen.retime.approach import jerk_limited_move
from trajgen.solve.transfer import MAX_VIAS, TransferPlanner, TransferSettings

if TYPE_CHECKING:
    from trajgen.inputs.build import Setup
    from trajgen.retime.toppra_stretch import ProcessTiming


def lift_off(setup: Setup, q_full: np.ndarray, P: pin.SE3, distance: float, waypoint: int = 0) -> np.ndarray:
    """The configuration that holds the contact ``distance`` (m) off the tool surface.

    The target P·Trans(0, 0, −d) moves the contact point d along the outward surface normal
    of the shoe (F's −z): at zero task error the shoe then stands d away from the tool along
    the tool's normal. Solved by the same closed loop (and null-space objectives) as the path,
    in one go; when that configuration touches something (the closed loop took the arm into
    the held shoe, say) or leaves the joint limits (a path end close to a limit), again in steps
    of ``LIFT_STEP`` along the normal, so that the objectives (clearance, joint limits) act all
    the way up as they do along the path. The result may still be outside the limits: the
    approach and retract do not use such a pose (:func:`assemble`).
    """
    integ = setup.integrator

    def solve(q0: np.ndarray, d: float) -> tuple[np.ndarray, float]:
        P_lift = P * pin.SE3(np.eye(3), np.array([0.0, 0.0, -d]))
        q, ev, _, _ = integ.converge(q0.copy(), P_lift, integ.settings.seed_iterations)
        return q, ev.position_error

    q, err = solve(q_full, distance)
    touches = setup.scene is not None and setup.scene.in_collision(q[: setup.robot.n])
    if err <= 1e-3 and (touches or not setup.robot.within_limits(q[: setup.robot.n])):
        steps = max(1, math.ceil(distance / LIFT_STEP))
        q = q_full.copy()
        for k in range(1, steps + 1):
            q, err = solve(q, distance * k / steps)
    if err > 1e-3:
        raise NotConvergedError(
            f"no configuration holds the contact {distance * 1e3:.0f} mm off the tool",
            [Failure(FailureKind.UNREACHABLE, waypoint, round(float(setup.s_mm[waypoint]), 3), err, 1e-3,
                     Quantity.LENGTH, "approach/retract lift-off")],
        )
    return q[: setup.robot.n]


#: Step (m) of a lift-off solved along the normal (:func:`lift_off`).
LIFT_STEP = 0.005


def assemble(
    setup: Setup, timing: ProcessTiming, meta: dict, q_first: np.ndarray, q_last: np.ndarray
) -> JointTrajectory:
    """Approach + process (TOPP-RA) + retract, joined at rest.

    Approach: home → a lift-off configuration ``process.approach_mm`` off the tool at the
    first waypoint → the first waypoint (ruckig, jerk-limited, state to state); retract the
    same way back. ``meta``: the program's provenance header (:func:`trajgen.job.provenance`).
    The short lift-off legs keep the joint-space moves from sweeping the
    held shoe (or the tool) through the machine. When every such simple move touches
    something, the transfer planner (:mod:`trajgen.solve.transfer`) finds via points around the
    obstacles; when it finds none, the job fails with a ``collision`` on the approach or
    retract instead of writing a program that would crash.
    """
    r = setup.robot
    rate = setup.cell.output.rate_hz
    jmax = r.jerk if r.jerk is not None else 10.0 * r.acceleration
    q_start, q_end = timing.q[0], timing.q[-1]
    d = setup.cell.process.approach

    def chain(points: list[np.ndarray], straight: bool = False):
        qs, qds, qdds = [], [], []
        for a, b in zip(points[:-1], points[1:], strict=True):
            _, q_, qd_, qdd_ = jerk_limited_move(a, b, r.velocity, r.acceleration, jmax, rate, straight=straight)
            skip = 1 if qs else 0  # legs meet at rest: the joint sample appears once
            qs.append(q_[skip:])
            qds.append(qd_[skip:])
            qdds.append(qdd_[skip:])
        return np.vstack(qs), np.vstack(qds), np.vstack(qdds)

    def reachable_lift(q_contact_full: np.ndarray, wp: int, dist: float) -> np.ndarray | None:
        """The lift-off pose ``dist`` off the tool, or None where no configuration holds it (a path
        end the arm reaches only in contact: the move is then planned without that via point)."""
        try:
            return lift_off(setup, q_contact_full, setup.poses[wp], dist, wp)
        except NotConvergedError:
            return None

    def candidates(q_contact_full: np.ndarray, wp: int, q_path: np.ndarray) -> list[list[np.ndarray]]:
        """Via points between home and the path end (waypoint ``wp``), simplest first; without a
        lift-off pose that any configuration holds (at d, d/2 or d/4), the direct move."""
        if d <= 0:
            return [[r.home, q_path]]
        lift = next((q for k in (1.0, 0.5, 0.25) if (q := reachable_lift(q_contact_full, wp, k * d)) is not None),
                    None)
        if lift is None:
            return [[r.home, q_path]]
        out = [[r.home, lift, q_path]]
        far = reachable_lift(q_contact_full, wp, 3.0 * d)
        if far is not None:
            out.append([r.home, far, lift, q_path])
            # turn the wrist at home first (where there is room), then move the arm
            wrist = r.home.copy()
            wrist[-3:] = far[-3:]
            out.append([r.home, wrist, far, lift, q_path])
        return out

    def lower_lifts(q_contact_full: np.ndarray, wp: int, q_path: np.ndarray) -> list[list[np.ndarray]]:
        """Closer lift-off poses, for when the usual ones touch something themselves, and the direct move."""
        if d <= 0:
            return []
        lifts = [reachable_lift(q_contact_full, wp, k * d) for k in (0.5, 0.25)]
        return [[r.home, q, q_path] for q in lifts if q is not None] + [[r.home, q_path]]

    def first_clear(options: list[list[np.ndarray]], reverse: bool, waypoint: int, phase: str, closer):
        hits: list[tuple[str, str]] = []
        outside = 0
        for pts in options:
            if not all(r.within_limits(p) for p in pts):
                outside += 1  # a lift-off pose past a joint limit (the path ends near one)
                continue
            legs = chain(pts[::-1] if reverse else pts)
            if setup.scene is None:
                return legs
            hit = _sweep_collision(setup, legs[0])
            if not hit:
                return legs
            hits = hits or hit
        # every simple move touches something: plan around the obstacles, from home to the
        # farthest lift-off pose (then straight down to the path), else to a nearer one
        for pts in [*((options[1], options[0]) if len(options) > 1 else options), *closer()]:
            if not all(r.within_limits(p) for p in pts):
                outside += 1
                continue
            legs = _planned_transfer(setup, pts, reverse, chain)
            if legs is not None:
                return legs
        if not hits and outside:
            raise NotConvergedError(
                f"no {phase} between home and the path within the joint limits: every lift-off pose tried "
                "leaves them (the path ends close to a limit)",
                [Failure(FailureKind.JOINT_LIMIT, waypoint, round(float(setup.s_mm[waypoint]), 3), 0.0, 0.0,
                         Quantity.ANGLE, f"{phase} lift-off")],
            )
        pair = "|".join(hits[0]) if hits else ""
        raise NotConvergedError(
            f"no collision-free {phase} between home and the path (every move tried touches {pair}); "
            "move the robot's home or the tool",
            [Failure(FailureKind.COLLISION, waypoint, round(float(setup.s_mm[waypoint]), 3), 0.0,
                     setup.integrator.settings.clearance_min, Quantity.LENGTH, f"{phase}: {pair}")],
        )

    last = len(setup.poses) - 1
    qa, qda, qdda = first_clear(candidates(q_first, 0, q_start), False, 0, "approach",
                                lambda: lower_lifts(q_first, 0, q_start))
    qr, qdr, qddr = first_clear(candidates(q_last, last, q_end), True, last, "retract",
                                lambda: lower_lifts(q_last, last, q_end))
    # the approach's last sample is the process's first (both at rest at q_start): drop it
    parts = [(qa[:-1], qda[:-1], qdda[:-1], "approach"), (timing.q, timing.qd, timing.qdd, "process"),
             (qr[1:], qdr[1:], qddr[1:], "retract")]
    q = np.vstack([p[0] for p in parts])
    qd = np.vstack([p[1] for p in parts])
    qdd = np.vstack([p[2] for p in parts])
    phase = np.concatenate([np.full(len(p[0]), p[3], dtype=object) for p in parts]).astype(str)
    t = np.arange(len(q)) / rate
    wp_t = timing.waypoint_times + (len(qa) - 1) / rate
    return JointTrajectory(t, q, qd, qdd, phase, list(r.joint_names), rate, wp_t, dict(meta))


def _planned_transfer(setup: Setup, pts: list[np.ndarray], reverse: bool, chain):
    """The simple move ``pts`` (home, lift-off poses, path end) with its first leg replaced by a
    planned collision-free path from home to the first lift-off pose; None when none is found.

    The legs run phase-synchronised (straight in joint space, as planned) and the sampled move is
    checked once more on the exact geometry, every sample; a move that still touches is planned
    again with twice the margin and half the check spacing.
    """
    scene, r = setup.scene, setup.robot
    home, target, rest = pts[0], pts[1], pts[2:]
    nearest = (scene.min_distance(home), scene.min_distance(target))
    room = min(x.distance if x is not None else math.inf for x in nearest)
    if room <= 0.0:
        return None
    margin = min(TransferSettings.margin, 0.5 * room)
    for attempt in range(2):
        st = TransferSettings(margin=margin, resolution=TransferSettings.resolution / 2**attempt)
        path = TransferPlanner(scene, r.lower, r.upper, st).plan(home, target)
        if path is None or len(path) - 2 > MAX_VIAS:
            return None
        full = [*path, *rest]
        legs = chain(full[::-1] if reverse else full, straight=True)
        if not _sweep_collision(setup, legs[0], spacing=0.5 * st.resolution):
            return legs
        margin = min(2.0 * margin, 0.5 * room)
    return None


def _sweep_collision(
    setup: Setup, q: np.ndarray, stride: int = 5, spacing: float | None = None
) -> list[tuple[str, str]]:
    """The first contact of a joint-space move (samples q), or []: exact geometry, every ``stride``
    samples, or (``spacing``, rad) at samples no joint has moved more than that between, and the last."""
    scene = setup.scene
    if spacing is None:
        idx = [*range(0, len(q), stride), len(q) - 1]
    else:
        idx, ref = [0], q[0]
        for i in range(1, len(q)):
            if float(np.abs(q[i] - ref).max()) > spacing:
                idx.append(i - 1 if i - 1 > idx[-1] else i)
                ref = q[idx[-1]]
        idx.append(len(q) - 1)
    for i in idx:
        hit = scene.in_collision(q[i])
        if hit:
            return hit
    return []
