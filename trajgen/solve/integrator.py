"""The Fig. 9 loop: null-space integration of the augmented robot along the path.

At every step (DESIGN.md §3, paper eqs. 2, 3, 16, 18)::

    H   = blockdiag(H_m(q_r), H_v)                 CRBA + virtual inertia (eq. 16)
    J̄   = H⁻¹ Jᵀ (J H⁻¹ Jᵀ + λ² I)⁻¹               weighted damped generalised inverse (eq. 3)
    N   = I − J̄ J                                  null-space projector
    Δq  = J̄ e  +  N (−H⁻¹ ∇p) α                     primary task + gradient projection (eq. 18)

``e`` is the task error against the *next* target on the path: to first order
e(s_{k+1}) = e(s_k) + Δx_d, so one solve carries the feed-forward of the target's
motion (Δx_d) and the feedback on the current error (gain K = ``optimize.gain`` per step).
λ is zero unless the weighted Jacobian's smallest singular value falls below a threshold
(damped least squares near singularities); the achieved error is measured at every
waypoint and reported, never hidden. Each step is bounded (a trust region per joint),
so a light virtual mechanism cannot make H⁻¹∇p explode, and the null step length is
α = k · ramp(criticality) · Δ_null / max|N H⁻¹∇p| (normalised gradient projection:
the projected step's length grows as c², c = criticality ≤ 2). The maths of one step is in
:mod:`trajgen.solve.nullspace`, one pure function per equation; :meth:`NullSpaceIntegrator.step`
composes them.

Between waypoints the target moves in sub-steps of at most ``step`` (position linear,
orientation slerp), each with its null-space step. At each waypoint a few closed-loop
corrections bring the error under half the tolerance, each with its null step too; with
``correction_null_steps = "sub_steps"`` only as many of them as there were sub-steps take the
full null step, later ones only while an objective is at or past its threshold (null-space
motion then grows with path progress, not with the number of corrections a hard waypoint
needs, which can make joints jump there). Then the convergence checks of DESIGN.md §3 are
recorded.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field

import eigenpy
import numpy as np
import pinocchio as pin

from trajgen.failures import Failure, FailureKind, Quantity, merge_failures
from trajgen.model.contact import ContactTask, TaskEvaluation
from trajgen.model.settings import STEP_ANGLE, choice, si_default, trust_bounds
from trajgen.solve import nullspace as ns
from trajgen.solve.ik import IKTolerances, solve_ik
from trajgen.solve.objectives.base import Objective, ObjectiveValue, StepContext

FAILURE_KINDS = tuple(k.value for k in FailureKind)

_LLT_OK = eigenpy.ComputationInfo.Success

#: What automatic recovery tries on a failing stretch, in order (factors on ``null_gain``,
#: ``step`` and the corridor pull, or a value of ``correction_null_steps``). These replace the
#: per-cell tuning that the bundled cells once needed.
RECOVERY_SCHEDULE: tuple[dict, ...] = (
    {"null_gain": 2.0},
    {"null_gain": 4.0, "correction_null_steps": "sub_steps"},
    {"null_gain": 2.0, "step": 0.5},
    {"null_gain": 8.0, "correction_null_steps": "sub_steps", "step": 0.5},
    {"reference_gain": 4.0, "null_gain": 0.5},
    {"reference_gain": 2.0, "reference_fast": True},
)


@dataclass
class IntegratorSettings:
    """Integration settings, SI (m, rad)."""

    # the cell's settings: defaults declared once, in trajgen.model.settings
    tol_position: float = si_default("tol_position")
    tol_orientation: float = si_default("tol_orientation")
    step: float = si_default("step")  # max target motion per sub-step (m)
    step_angle: float = STEP_ANGLE  # max target rotation per sub-step (rad)
    gain: float = si_default("gain")  # K: share of the error removed per step
    null_gain: float = si_default("null_gain")  # k of eq. 18 (scales the normalised null step)
    # which closed-loop corrections at a waypoint take the full null step: "all", or "sub_steps"
    # (as many as there were sub-steps to the waypoint; later ones only past a threshold)
    correction_null_steps: str = choice("correction_null_steps").default
    max_step: np.ndarray | None = None  # per-joint trust region (rad or m) per step (None: settings.trust_bounds)
    max_null_step: np.ndarray | None = None  # per-joint null-space step (rad or m)
    max_iterations: int = int(si_default("max_iterations"))  # closed-loop corrections per waypoint
    seed_iterations: int = 3000  # closed-loop iterations from home to the first waypoint
    strategy: str = choice("strategy").default  # or "weighted"
    weights: dict[str, float] = field(default_factory=dict)
    damping_threshold: float = 1e-3  # σ_min/σ_max below which damping starts
    damping_max: float = 1e-2  # largest λ² relative to σ_max²
    max_joint_step: float = si_default("max_joint_step")  # between consecutive waypoints (robot joints)
    clearance_min: float = si_default("clearance_min")
    manipulability_min: float = si_default("manipulability_min")
    relax_rows: tuple[int, ...] = ()  # task rows that may leave the primary task (tilt)
    relax_tolerance: float = 0.0  # their tolerance (rad)


@dataclass
class WaypointRecord:
    """What the integrator achieved at one waypoint."""

    index: int
    s_mm: float
    q: np.ndarray
    position_error: float
    orientation_error: float
    iterations: int
    margins: dict[str, ObjectiveValue]
    active: str
    relaxed: bool
    tilt_error: float = 0.0


@dataclass
class IntegrationResult:
    q: np.ndarray  # (m, n + n_v) configuration at each waypoint
    records: list[WaypointRecord]
    failures: list[Failure]
    steps: int
    seconds: float
    seed_q: np.ndarray
    adaptations: list[dict]

    @property
    def converged(self) -> bool:
        return not self.failures


#: Joint motion allowed per radian of the surface normal's own turn between two waypoints.
TURN_ALLOWANCE = 2.0

#: Halvings of the path between two waypoints by which :meth:`NullSpaceIntegrator.continuous`
#: follows a joint step beyond the allowance (down to 1/64): a jump still there is a discontinuity.
CONTINUITY_DEPTH = 6

#: The continuation's IK (:meth:`NullSpaceIntegrator.continuous`): the corridor search's
#: tolerances and stall rule, and its budget per solve from the last solution.
CONTINUITY_IK = IKTolerances()
CONTINUITY_ITERATIONS = 25

#: Criticality by which :meth:`NullSpaceIntegrator.settle` must improve its worst margin within
#: its patience; a slower crawl (a start pressed against an obstacle) is over.
SETTLE_PROGRESS = 1e-3

#: Corrections without a 1 % smaller task error after which :meth:`NullSpaceIntegrator.converge`
#: gives up before its iteration budget.
CONVERGE_PATIENCE = 200


def path_turn_allowance(poses: list[pin.SE3]) -> np.ndarray:
    """Per waypoint i (0 at the first), the joint step that the surface's own curvature demands
    from waypoint i − 1 to i: TURN_ALLOWANCE × the turn of the contact normal, i.e. of the x and
    y components of log3(R_{i−1}ᵀR_i) (the part about the normal, z, is the feed direction
    turning: a corner of the path, not of the surface, and gets no allowance).

    The discontinuity check (DESIGN.md §3, ``max_joint_step_deg``) is meant to catch posture
    changes; a path sampled coarsely where the surface curves fast (a raster over the toe:
    7–8° per waypoint) demands joint steps of about that turn, which are no posture change.
    The check therefore allows max_joint_step plus this (docs/deviations.md).
    """
    out = np.zeros(len(poses))
    for i in range(1, len(poses)):
        w = pin.log3(poses[i - 1].rotation.T @ poses[i].rotation)
        out[i] = TURN_ALLOWANCE * math.hypot(float(w[0]), float(w[1]))
    return out


class NullSpaceIntegrator:
    """Redundancy resolution with gradient projection along a path of contact poses.

    Parameters
    ----------
    task:
        The contact task (augmented robot + virtual mechanism).
    objectives:
        Secondary objectives acting in the null space (``optimize.objectives``).
    monitors:
        Objectives that are only *checked* at waypoints (margins for convergence and the
        report), e.g. clearance when it is not optimised. ``objectives`` are checked too.
    virtual_inertia:
        Diagonal of H_v, shape (n_v,).
    settings:
        :class:`IntegratorSettings`.
    """

    def __init__(
        self,
        task: ContactTask,
        objectives: list[Objective],
        monitors: list[Objective],
        virtual_inertia: np.ndarray,
        settings: IntegratorSettings,
    ) -> None:
        self.task = task
        self.objectives = list(objectives)
        names = {o.name for o in self.objectives}
        self.monitors = self.objectives + [m for m in monitors if m.name not in names]
        self.settings = settings
        self.n = task.n
        self.nv = task.nv
        self.dof = task.dof
        self.Hv = np.asarray(virtual_inertia, dtype=float).reshape(self.nv)
        self.steps = 0
        self._H = np.zeros((self.dof, self.dof))
        self._H[self.n :, self.n :] = np.diag(self.Hv) if self.nv else np.zeros((0, 0))
        st = settings
        default_step, default_null = trust_bounds(self.n, task.tool.prismatic)
        self.max_step = default_step if st.max_step is None else np.asarray(st.max_step)
        self.max_null = default_null if st.max_null_step is None else np.asarray(st.max_null_step)
        self._max_step_l = self.max_step.tolist()
        self._max_null_l = self.max_null.tolist()
        self.on_target = None  # callback(P) before each step: objectives that need the target
        # callback(index, count, s_mm) after each waypoint is integrated (progress displays)
        self.on_waypoint: Callable[[int, int, float], None] | None = None
        # the corridor of the global stage: q_ref(s_mm), followed as the lowest-priority task
        self.reference: Callable[[float], np.ndarray] | None = None
        self.reference_gain = 0.2  # share of the gap q_ref − q closed per step (in the null space)
        self.reference_fast = False  # bound the pull by half the step's trust region, not the null step's
        self.reference_drift = math.radians(20.0)  # farther from the corridor (a robot joint): recover
        self.reference_yield = 1.0  # criticality at which the objectives take over from the corridor
        self._memo: tuple[np.ndarray, list[ObjectiveValue]] | None = None  # (q, values) of the last measure
        # per waypoint, the joint step the path's own turn demands on top of max_joint_step
        # (:func:`path_turn_allowance`; None: max_joint_step alone)
        self.turn_allowance: np.ndarray | None = None
        # the path's contact poses (set with turn_allowance): where the discontinuity check
        # samples the path between two waypoints (:meth:`continuous`; None: it does not)
        self.path: list[pin.SE3] | None = None
        self.relaxed_rows = np.array([r for r in range(6) if r not in st.relax_rows])
        # the fused step (:meth:`fused_step`) for the common case: the same operations as
        # :meth:`composed_step` in the same order, so the same bits, with less Python around them
        self.fused = True
        self._max_step_a = np.asarray(self._max_step_l, dtype=float)
        # the virtual joints' ranges: bounds of the step (:meth:`_saturated`)
        self._v_lower = np.asarray(task.tool.lower, dtype=float)
        self._v_upper = np.asarray(task.tool.upper, dtype=float)
        self._max_null_a = np.asarray(self._max_null_l, dtype=float)

    # -- one step ---------------------------------------------------------------------
    def step(
        self,
        q: np.ndarray,
        P: pin.SE3,
        relaxed: bool = False,
        ev: TaskEvaluation | None = None,
        null: bool = True,
        q_ref: np.ndarray | None = None,
    ) -> tuple[np.ndarray, TaskEvaluation, ObjectiveValue | None]:
        """One redundancy-resolution step at q towards the target P. Returns (q_next, eval, active).

        :meth:`composed_step` is the reference; with :attr:`fused` (the default) a step that
        tracks every task row and follows no corridor is taken by :meth:`fused_step`, which
        gives the same configuration to the bit, faster.
        """
        if self.fused and not relaxed and q_ref is None:
            out = self.fused_step(q, P, ev, null)
        else:
            out = self.composed_step(q, P, relaxed, ev, null, q_ref)
        v = out[0][self.n :]
        if np.any(v < self._v_lower) or np.any(v > self._v_upper):
            return self._saturated(q, P, relaxed, null, q_ref, out)
        return out

    def _saturated(
        self, q: np.ndarray, P: pin.SE3, relaxed: bool, null: bool, q_ref: np.ndarray | None,
        out: tuple[np.ndarray, TaskEvaluation, ObjectiveValue | None],
    ) -> tuple[np.ndarray, TaskEvaluation, ObjectiveValue | None]:
        """The step again, with the virtual joints it took out of their ranges held at their bounds.

        A virtual joint's range is the tool's surface itself (the roller's length, the spray's
        stand-off, the wheel's usable rim): beyond it there is no contact, so it is a bound, not a
        preference. The step is taken again by :meth:`composed_step` with those joints' task-Jacobian
        columns left out (H_v is diagonal, so a joint without a column gets no task motion: the other
        joints take the task), and every virtual joint is then clipped to its range (the objectives'
        null step may still push it). Without this a light virtual joint ran out of its range by
        tens of millimetres while the robot followed, and the job failed with the shoe in the roller's
        motor (suite seed 26, cases 5 and 11).
        """
        n = self.n
        q_next, ev, _ = out
        over = np.nonzero((q_next[n:] < self._v_lower) | (q_next[n:] > self._v_upper))[0]
        J = ev.jacobian.copy()
        J[:, n + over] = 0.0
        self.steps -= 1  # the same step, taken again
        q_next, _, active = self.composed_step(q, P, relaxed, TaskEvaluation(ev.error, J, ev.F, ev.T), null, q_ref)
        q_next[n:] = np.clip(q_next[n:], self._v_lower, self._v_upper)
        return q_next, ev, active

    def composed_step(
        self,
        q: np.ndarray,
        P: pin.SE3,
        relaxed: bool = False,
        ev: TaskEvaluation | None = None,
        null: bool = True,
        q_ref: np.ndarray | None = None,
    ) -> tuple[np.ndarray, TaskEvaluation, ObjectiveValue | None]:
        """The reference step (arguments and result as :meth:`step`).

        Composes the functions of :mod:`trajgen.solve.nullspace`: the weighted damped inverse of the
        task rows, the task step, the normalised null step of the acting objective, the
        corridor's pull and the tilt rows (each in the null space of the task and of the acting
        objective), then the trust region.

        ``ev`` may pass the task evaluated at (q, P) already; the returned one is at q, not q_next.
        ``null=False``: the objective's null step only when it is at or past its threshold
        (criticality ≥ 1); the task step (tracked tilt rows included) as always.
        ``q_ref``: the corridor's configuration here; the step is pulled towards it in the null
        space of the task and of the acting objective (:meth:`_reference_step`).
        """
        st = self.settings
        n = self.n
        if self.on_target is not None:
            self.on_target(P)
        if ev is None:
            ev = self.task.evaluate(q, P)
        if relaxed:
            J = ev.jacobian[self.relaxed_rows]
            e = ev.error[self.relaxed_rows] * st.gain
        else:
            J = ev.jacobian
            e = ev.error * st.gain
        H = self._H
        # CRBA fills the upper triangle; Eigen's LLT reads the lower one: pass the transpose
        H[:n, :n] = self.task.robot.inertia_upper(q[:n]).T
        inv = ns.task_inverse(H, J, st.damping_threshold, st.damping_max)
        dq = ns.task_step(inv, e)
        active = None
        objective = None  # the acting objective's constraint on the lower-priority tasks
        if self.objectives:
            ctx = StepContext(q=q, n=n, robot=self.task.robot, jacobian=ev.jacobian, extra={"eval": ev})
            values = self._objective_values(ctx)
            grad, crit, active = self._select(values)
            # following a corridor (chosen for its margins), the objectives step in only at or
            # past their thresholds; below them the corridor steers the null space
            follow = q_ref is not None and crit < self.reference_yield
            if (crit > 0.0 if null else crit >= 1.0) and not follow and np.any(grad):
                moved = ns.null_step(inv, grad, st.null_gain * ns.ramp(crit), self._max_null_l)
                if moved is not None:
                    dq = dq + moved[0]
                    objective = ns.objective_direction(grad, moved[1])
        if q_ref is not None:
            dq = dq + self._reference_step(q, q_ref, inv, objective)
        if relaxed:
            dq = dq + self._tilt_step(ev, inv, objective, dq)
        dq = ns.trust_region(dq, self._max_step_l)
        self.steps += 1
        return q + dq, ev, active

    def fused_step(
        self, q: np.ndarray, P: pin.SE3, ev: TaskEvaluation | None, null: bool
    ) -> tuple[np.ndarray, TaskEvaluation, ObjectiveValue | None]:
        """:meth:`composed_step` with every task row tracked and no corridor, in one function.

        The same floating-point operations in the same order (Cholesky of H and of J H⁻¹ Jᵀ by
        Eigen, the same products; per-joint maxima over the same quotients, taken by numpy):
        the same bits. What it leaves out is Python: no intermediate objects, no constraint for
        lower-priority tasks (there are none), the bounds as arrays.
        """
        st = self.settings
        n = self.n
        if self.on_target is not None:
            self.on_target(P)
        if ev is None:
            ev = self.task.evaluate(q, P)
        J = ev.jacobian
        H = self._H
        # CRBA fills the upper triangle; Eigen's LLT reads the lower one: pass the transpose
        H[:n, :n] = self.task.robot.inertia_upper(q[:n]).T
        llt = eigenpy.LLT(H)
        WJt = llt.solve(J.T)  # H⁻¹ Jᵀ
        A = J @ WJt
        llt_a = eigenpy.LLT(A)
        if llt_a.info() == _LLT_OK and llt_a.rcond() > 4.0 * st.damping_threshold**2:
            solve = llt_a.solve  # λ = 0 (ns.damped_solver's test)
        else:
            solve = ns.damped_solver(A, st.damping_threshold, st.damping_max)
        dq = WJt @ solve(ev.error * st.gain)  # J^# K e
        active = None
        if self.objectives:
            ctx = StepContext(q=q, n=n, robot=self.task.robot, jacobian=J, extra={"eval": ev})
            grad, crit, active = self._select(self._objective_values(ctx))
            if (crit > 0.0 if null else crit >= 1.0) and grad.any():
                z = -llt.solve(grad)
                zn = z - WJt @ solve(J @ z)  # N H⁻¹(−∇p)
                za = np.abs(zn)
                zmax = float((za / self._max_null_a).max())
                if zmax > 0.0 and za.max() > 1e-9 * np.abs(z).max():
                    dq = dq + (st.null_gain * ns.ramp(crit) / zmax) * zn
        over = float((np.abs(dq) / self._max_step_a).max())
        if over > 1.0:
            dq = dq / over
        self.steps += 1
        return q + dq, ev, active

    def _reference_step(
        self, q: np.ndarray, q_ref: np.ndarray, inv: ns.TaskInverse, objective: ns.ObjectiveDirection | None
    ) -> np.ndarray:
        """The pull towards the corridor, as the lowest-priority task::

            Δq_c = N_A z,   z = k_c (q_ref − q)

        with N_A the H-weighted projector onto the null space of the task J and, when an
        objective acts, of its gradient g (:func:`trajgen.solve.nullspace.project`): the corridor steers
        only the freedom that the task and the critical objective leave, and never fights either
        to first order. Bounded per joint by the null-step trust region, or (``reference_fast``, a
        recovery attempt) by half the step's trust region: a corridor may ask for a fast
        reconfiguration (a 7-axis arm's self-motion) that the objectives' null step could not
        follow.
        """
        zn = ns.project(inv, self.reference_gain * (q_ref - q), objective)
        if self.reference_fast:
            return ns.trust_region(zn, self._max_step_l, 2.0)
        return ns.trust_region(zn, self._max_null_l)

    def _tilt_step(
        self, ev: TaskEvaluation, inv: ns.TaskInverse, objective: ns.ObjectiveDirection | None, dq: np.ndarray
    ) -> np.ndarray:
        """The relaxed (tilt) rows' step after the step ``dq`` so far (:func:`trajgen.solve.nullspace.tilt_step`).

        Priorities: the remaining task rows (primary, ``inv``), the critical objective's gradient
        (secondary, when it acts), then the tilt rows, whose error K e_t − J_t Δq is removed as far
        as the null space left by both allows. The tolerance is kept by the adaptation (restore
        when the tilt passes it).
        """
        st = self.settings
        rr = list(st.relax_rows)
        Jt = ev.jacobian[rr]
        r = ev.error[rr] * st.gain - Jt @ dq
        return ns.tilt_step(inv, Jt, r, objective, st.damping_threshold, st.damping_max, self._max_null_l)

    def _select(self, values: list[ObjectiveValue]) -> tuple[np.ndarray, float, ObjectiveValue | None]:
        """Most-critical objective (paper §4) or a weighted sum of all."""
        if self.settings.strategy == "weighted":
            grad = np.zeros(self.dof)
            crit = 0.0
            best = None
            for v in values:
                w = self.settings.weights.get(v.name, 1.0)
                if v.criticality > 0.0:
                    gmax = float(np.abs(v.gradient).max())
                    if gmax > 0:
                        grad += w * min(1.0, v.criticality) * v.gradient / gmax
                crit = max(crit, v.criticality)
                if best is None or v.criticality > best.criticality:
                    best = v
            return grad, min(1.0, crit), best
        best = max(values, key=lambda v: v.criticality)
        return best.gradient, best.criticality, best

    # -- the path ---------------------------------------------------------------------
    def converge(
        self,
        q: np.ndarray,
        P: pin.SE3,
        iterations: int,
        relaxed: bool = False,
        null_steps: int | None = None,
        q_ref: np.ndarray | None = None,
    ) -> tuple[np.ndarray, TaskEvaluation, int, ObjectiveValue | None]:
        """Closed-loop corrections at a fixed target until the error is below half the tolerance.

        ``null_steps``: how many corrections take the objectives' full null step (None: all);
        later ones take it only while an objective is at or past its threshold. Along the path
        this is the number of sub-steps to the waypoint, so that the null-space motion grows
        with path progress, not with the number of corrections a hard waypoint needs.
        """
        if self.on_target is not None:
            self.on_target(P)
        ev = self.task.evaluate(q, P)
        active = None
        it = 0
        best, since = math.inf, 0
        while it < iterations and not self._tight(ev, relaxed):
            q, _, active = self.step(q, P, relaxed, ev, null_steps is None or it < null_steps, q_ref)
            ev = self.task.evaluate(q, P)
            it += 1
            # stalled: the null-space motion holds the error above the tolerance (a strong gain
            # pressing against an obstacle); more corrections would not tighten it
            err = self._error_ratio(ev)
            if err < 0.99 * best:
                best, since = err, 0
            else:
                since += 1
                if since >= CONVERGE_PATIENCE:
                    break
        return q, ev, it, active

    def _tight(self, ev: TaskEvaluation, relaxed: bool) -> bool:
        st = self.settings
        if ev.position_error > 0.5 * st.tol_position:
            return False
        if relaxed:
            keep = [r for r in (3, 4, 5) if r not in st.relax_rows]
            ang = float(np.linalg.norm(ev.error[keep]))
            return ang <= 0.5 * st.tol_orientation
        return ev.orientation_error <= 0.5 * st.tol_orientation

    def seed(self, P0: pin.SE3, q_home: np.ndarray, qv_seeds: list[np.ndarray]) -> np.ndarray:
        """Start configuration: the closed loop from home (and each virtual seed) to P0; best margin wins."""
        best = None
        for qv in qv_seeds:
            q = np.concatenate([q_home, qv])
            q, ev, _, _ = self.converge(q, P0, self.settings.seed_iterations)
            q, ev = self.settle(q, P0, ev, self.settings.seed_iterations)
            score = self._score(q, ev)
            if best is None or score > best[0]:
                best = (score, q)
        assert best is not None
        return best[1]

    def settle(
        self, q: np.ndarray, P: pin.SE3, ev: TaskEvaluation, iterations: int, patience: int = 50
    ) -> tuple[np.ndarray, TaskEvaluation]:
        """Keep stepping at the fixed target P while a margin is at or past its threshold.

        The closed loop of :meth:`converge` stops as soon as the task is tracked, which can leave
        a joint (a light virtual joint above all) out of its range or a body too close. While the
        worst criticality of the optimised objectives is ≥ 1, the null-space motion goes on
        (tracking the task), until every criticality is below 1, the worst has not improved for
        ``patience`` steps, or after ``iterations`` steps; then the task is tightened again.
        """
        if not self.objectives:
            return q, ev
        names = {o.name for o in self.objectives}

        def worst_of(q, ev):
            return max((v.criticality for k, v in self.measure(q, ev).items() if k in names), default=0.0)

        worst = best = worst_of(q, ev)
        if worst < 1.0:
            return q, ev
        since = k = 0
        while worst >= 1.0 and k < iterations and since < patience:
            q, _, _ = self.step(q, P, False, ev)
            ev = self.task.evaluate(q, P)
            worst = worst_of(q, ev)
            if worst < best - SETTLE_PROGRESS:
                best, since = worst, 0
            else:
                since += 1
            k += 1
        q, ev, _, _ = self.converge(q, P, iterations)
        return q, ev

    def _error_ratio(self, ev: TaskEvaluation) -> float:
        """The task error in tolerances: position / tol_position + orientation / tol_orientation."""
        return ev.position_error / self.settings.tol_position + ev.orientation_error / max(
            self.settings.tol_orientation, 1e-12
        )

    def _score(self, q: np.ndarray, ev: TaskEvaluation) -> float:
        """Larger is better: tracked, then the smallest margin (1 − criticality)."""
        err = self._error_ratio(ev)
        margins = self.measure(q, ev)
        worst = max((m.criticality for m in margins.values()), default=0.0)
        return -(max(0.0, err - 1.0)) * 10.0 - worst

    def _objective_values(self, ctx: StepContext) -> list[ObjectiveValue]:
        """Every objective at ctx.q, reusing what :meth:`measure` found at the same q.

        Only objectives marked ``target_free`` (their value depends on q alone, not on the target
        of the step) are reused.
        """
        memo = self._memo
        # the same test as np.array_equal (shape, then each float ==), without its overhead
        hit = memo is not None and memo[0].tolist() == ctx.q.tolist()
        return [
            memo[1][k] if hit and getattr(o, "target_free", False) else o.evaluate(ctx)
            for k, o in enumerate(self.objectives)
        ]

    def measure(self, q: np.ndarray, ev: TaskEvaluation) -> dict[str, ObjectiveValue]:
        """Every monitor's margin at q (the waypoint's target must be current).

        The optimised objectives are evaluated with their gradients and kept for the next step,
        which starts at this q; the monitors only (no gradient).
        """
        ctx = StepContext(q=q, n=self.n, robot=self.task.robot, jacobian=ev.jacobian, extra={"eval": ev})
        values = [o.evaluate(ctx) for o in self.objectives]
        self._memo = (q.copy(), values)
        out = {v.name: v for v in values}
        ctx.need_gradient = ctx.need_value = False  # the monitors' margins only
        for m in self.monitors:
            if m.name not in out:
                out[m.name] = m.evaluate(ctx)
        return {m.name: out[m.name] for m in self.monitors}

    def run(
        self,
        poses: list[pin.SE3],
        s_mm: np.ndarray,
        q_home: np.ndarray,
        qv_seeds: list[np.ndarray],
        robot_seeds: list[np.ndarray] | None = None,
        finish_failed: bool = True,
        finish_at_most: int | None = None,
    ) -> IntegrationResult | None:
        """Integrate along the waypoint poses (workpiece_T_contact, m); several starts, best kept.

        The starts (home, then each of ``robot_seeds``, each combined with every virtual seed at
        the first waypoint) are tried in order. A start is integrated until its first failing
        waypoint, and the next start is tried; the first start that reaches the end without a
        failure is the result. If none does, every start is integrated on from where it stopped
        to the end (the same result as integrating it in one go), and the one with the fewest
        failing waypoints (then the smallest worst criticality) is kept for the diagnosis.
        ``finish_failed=False``: None instead of that diagnosis (the caller tries something else
        first; calling again with True gives the same diagnosis). ``finish_at_most``: only that
        many starts are integrated on, those that got farthest first (the first of equals): a
        diagnosis whose verdict is already known (the global stage's ``infeasible``) needs the
        metrics of one run along the whole path, not of every start (on case 22 of the robustness
        suite's seed 27, a Panda whose disc no posture reaches along the loop, 18 s instead of 48 on
        the shared 2-core machine).
        """
        t0 = time.perf_counter()
        steps0 = self.steps
        runs: list[_PathRun] = []
        chosen = None
        for qr0 in [q_home] + list(robot_seeds or []):
            run = _PathRun(self, poses, s_mm, qr0, qv_seeds)
            run.advance(stop_at_failure=True)
            runs.append(run)
            if run.finished and not run.failing:
                chosen = run
                break
        if chosen is None and not finish_failed:
            return None
        if chosen is None:
            best = None
            if finish_at_most is not None:  # the farthest first (a stable sort keeps the order of equals)
                runs = sorted(runs, key=lambda r: -r.next)[: max(1, finish_at_most)]
            for run in runs:
                run.advance(stop_at_failure=False)
                res = run.result()
                failing = sum(f.count for f in res.failures)
                worst = max(
                    (max((m.criticality for m in r.margins.values()), default=0.0) for r in res.records),
                    default=0.0,
                )
                if best is None or (failing, worst) < best[0]:
                    best = ((failing, worst), run)
            assert best is not None
            chosen = best[1]
        res = chosen.result()
        return self._stamped(res, t0, steps0)

    def run_recovering(
        self,
        poses: list[pin.SE3],
        s_mm: np.ndarray,
        q_start: np.ndarray,
        qv_seeds: list[np.ndarray],
        reference: Callable[[float], np.ndarray] | None = None,
        backtrack: int = 8,
        ahead: int = 8,
        max_sites: int = 12,
    ) -> IntegrationResult:
        """One start along the path, with automatic recovery instead of hand-set knobs.

        When a waypoint i fails, the run goes back to waypoint i − ``backtrack`` and integrates
        the stretch through i + ``ahead`` again with each setting of :data:`RECOVERY_SCHEDULE` in
        turn (a stronger null-space gain, the null step tied to the sub-steps, shorter sub-steps,
        a firmer pull towards the corridor), the cell's settings again after the stretch. The
        first attempt that clears the stretch is kept (``adaptations`` records it); when none
        does, the stretch is integrated with the cell's settings and its failure stays on record.
        When following a corridor, drifting farther than ``reference_drift`` from it (a robot
        joint) starts a recovery too, before the drift turns into a failure. At most
        ``max_sites`` sites are retried. ``reference``: the corridor q_ref(s_mm)
        to follow (:mod:`trajgen.solve.corridor`). Deterministic: the same inputs give the same run.
        """
        t0 = time.perf_counter()
        steps0 = self.steps
        saved_ref = self.reference
        self.reference = reference
        try:
            run = _PathRun(self, poses, s_mm, q_start, qv_seeds)
            n = self.n
            sites = 0
            watch_drift = True

            def drift(i: int) -> float:
                if reference is None or i < 0:
                    return 0.0
                return float(np.abs(run.Q[i][:n] - reference(float(s_mm[i]))[:n]).max())

            while not run.finished:
                i = run.next
                run.advance(stop_at_failure=True, until=i)
                failed = run.failing_from(i)
                drifted = watch_drift and drift(i) > self.reference_drift
                if not watch_drift and drift(i) < 0.5 * self.reference_drift:
                    watch_drift = True
                if not (failed or drifted) or i == 0 or sites >= max_sites:
                    continue
                sites += 1
                back = max(0, i - backtrack)
                fixed = False
                for k, attempt in enumerate(RECOVERY_SCHEDULE):
                    if ("reference_gain" in attempt or "reference_fast" in attempt) and reference is None:
                        continue
                    run.restore(back)
                    with self.overridden(attempt):
                        run.advance(stop_at_failure=True, until=i + ahead)
                    if not run.failing_from(back) and drift(run.next - 1) <= self.reference_drift:
                        run.adaptations.append(
                            {
                                "waypoint": back, "s_mm": float(s_mm[back]), "event": "recover",
                                "failed_at": i, "through": run.next - 1, "attempt": k + 1,
                                "cause": "failure" if failed else "drift",
                                "settings": dict(attempt),
                            }
                        )
                        fixed = True
                        break
                if not fixed:
                    run.restore(back)
                    run.advance(stop_at_failure=False, until=i)
                    if not failed:
                        watch_drift = False  # no attempt brings it back: go on without the corridor check
            res = run.result()
        finally:
            self.reference = saved_ref
        return self._stamped(res, t0, steps0)

    @contextmanager
    def overridden(self, attempt: dict):
        """Settings changed for a block (a recovery attempt, a retry): factors on ``null_gain``,
        ``step`` and ``reference_gain``; values for ``correction_null_steps``, ``reference_fast``
        and ``reference_yield``. Restored on leaving."""
        st = self.settings
        saved = (st.null_gain, st.step, st.correction_null_steps,
                 self.reference_gain, self.reference_fast, self.reference_yield)
        st.null_gain *= attempt.get("null_gain", 1.0)
        st.step *= attempt.get("step", 1.0)
        st.correction_null_steps = attempt.get("correction_null_steps", st.correction_null_steps)
        self.reference_gain *= attempt.get("reference_gain", 1.0)
        self.reference_fast = attempt.get("reference_fast", self.reference_fast)
        self.reference_yield = attempt.get("reference_yield", self.reference_yield)
        try:
            yield
        finally:
            (st.null_gain, st.step, st.correction_null_steps,
             self.reference_gain, self.reference_fast, self.reference_yield) = saved

    def _stamped(self, res: IntegrationResult, t0: float, steps0: int) -> IntegrationResult:
        """``res`` with the steps taken and the wall time since (t0, steps0)."""
        res.steps = self.steps - steps0
        res.seconds = time.perf_counter() - t0
        return res

    def _run_from(
        self, poses: list[pin.SE3], s_mm: np.ndarray, q_home: np.ndarray, qv_seeds: list[np.ndarray]
    ) -> IntegrationResult:
        """One start integrated along the whole path (no early stop)."""
        t0 = time.perf_counter()
        steps0 = self.steps
        run = _PathRun(self, poses, s_mm, q_home, qv_seeds)
        run.advance(stop_at_failure=False)
        res = run.result()
        return self._stamped(res, t0, steps0)

    # -- convergence checks (DESIGN.md §3) -----------------------------------------------
    def classify(self, records: list[WaypointRecord], Q: np.ndarray) -> list[Failure]:
        """Failures per waypoint, merged into stretches of the same kind and culprit."""
        raw: list[Failure] = []
        for i, r in enumerate(records):
            raw += self.waypoint_failures(r, Q[i - 1] if i else None, Q[i])
        return merge_failures(raw)

    def waypoint_failures(self, r: WaypointRecord, q_prev: np.ndarray | None, q: np.ndarray) -> list[Failure]:
        """The convergence checks of DESIGN.md §3 at one waypoint (q_prev: the waypoint before); SI."""
        st = self.settings
        raw: list[Failure] = []
        n = self.n
        K, Q = FailureKind, Quantity
        ang = r.orientation_error if not r.relaxed else None
        if r.position_error > st.tol_position or (ang is not None and ang > st.tol_orientation):
            far = r.position_error > 1e-3 or (ang is not None and ang > math.radians(1.0))
            if r.position_error > st.tol_position:
                val, thr, qty = r.position_error, st.tol_position, Q.LENGTH
            else:
                val, thr, qty = ang, st.tol_orientation, Q.ANGLE
            raw.append(self._failure(r, K.UNREACHABLE if far else K.TOLERANCE, val, thr, qty, ""))
        if r.relaxed and r.tilt_error > st.relax_tolerance + 1e-9:
            raw.append(self._failure(r, K.TOLERANCE, r.tilt_error, st.relax_tolerance, Q.ANGLE, "tilt"))
        jl = r.margins.get("joint_limits")
        if jl is not None and jl.margin < 0.0:
            j = jl.where
            is_virtual = j in self.task.tool.joint_names
            qty = Q.JOINT_LENGTH if is_virtual and self._prismatic(j) else Q.ANGLE
            raw.append(self._failure(r, K.JOINT_LIMIT, jl.margin, 0.0, qty, j))
        cl = r.margins.get("clearance")
        if cl is not None and cl.margin < st.clearance_min:
            raw.append(self._failure(r, K.COLLISION, cl.margin, st.clearance_min, Q.LENGTH, cl.where))
        sg = r.margins.get("singularity")
        if sg is not None and sg.margin < st.manipulability_min:
            raw.append(self._failure(r, K.SINGULARITY, sg.margin, st.manipulability_min, Q.NUMBER, sg.where))
        if q_prev is not None:
            d = np.abs(q[:n] - q_prev[:n])
            j = int(np.argmax(d))
            allowed = st.max_joint_step
            if self.turn_allowance is not None and r.index < len(self.turn_allowance):
                allowed += float(self.turn_allowance[r.index])
            # the step is known only to the waypoints' own tolerance: a step over the allowance by less
            # than tol_orientation is no evidence of a posture change (docs/deviations.md)
            if d[j] > allowed + st.tol_orientation and not self.continuous(q_prev, q, r.index, allowed):
                raw.append(self._failure(r, K.DISCONTINUITY, float(d[j]), allowed, Q.ANGLE,
                                         self.task.robot.joint_names[j]))
        return raw

    def continuous(self, q_a: np.ndarray, q_b: np.ndarray, i: int, allowed: float) -> bool:
        """Is the step from q_a (waypoint i − 1) to q_b (waypoint i), larger than the check allows,
        the motion the path itself demands there, only sampled too coarsely by the waypoints?
        ``allowed``: the joint step the check allows there (``max_joint_step`` + the turn allowance).

        The check of DESIGN.md §3 is meant to catch posture changes, but close to a singularity
        (a wrist near joint 5 = 0 under a raster's toe passes) the path demands of the joints
        several times the frame's turn per waypoint. The path between the two waypoints is
        followed from q_a: the pose A·exp6(t·log6(A⁻¹B)), the virtual joints moved as in the step
        (linearly), the robot joints by the minimum-norm closed loop (damped least squares, no
        null-space objectives: :func:`trajgen.solve.ik.solve_ik`), in steps halved until none moves the
        robot joints by more than the check allows between the two waypoints, down to 1/64 of the
        path between them (:data:`CONTINUITY_DEPTH`; at waypoint 1388 of the bundled polishing
        joint 5 passes within 1° of 0 and joint 6 turns by 36°, most of it in the first pieces). The step
        is continuous if that continuation gets there and ends within ``max_joint_step`` of q_b:
        what is left over is motion the path does not demand (a redundant arm's self-motion), and
        it is held to the check as before. A posture change (a wrist flip θ4 + π, −θ5, θ6 + π)
        ends the continuation on the old posture, a jump does not shrink with the halves: both
        stay discontinuities. A sharp turn of the frame (a raster's pass end, a corner of the feed
        direction) is followed the same way: what it demands of the arm is motion, and the retiming
        slows down for it; only a step the continuation cannot reproduce is a discontinuity (until
        the tenth session a turn larger than the allowance was one whatever the arm did, which
        refused motions that ``trajgen verify`` accepts). The continuation runs between the contact poses that
        q_a and q_b meet, not the path's own: their task errors ε_a, ε_b (within the tolerance, or a
        relaxed tilt's few degrees) are interpolated with the pose, the target P(t)·exp6(ε(t)), so a
        relaxed waypoint's configuration is where the continuation ends, not a tilt away from it.
        A configuration farther from its waypoint than the tolerances (and the relaxed tilt) allow
        says nothing about the path's motion: the step is then no continuous one.
        """
        if self.path is None or not 0 < i < len(self.path):
            return False
        n, task = self.n, self.task
        A, B = self.path[i - 1], self.path[i]
        twist = pin.log6(A.actInv(B)).vector

        # the contact poses the two configurations meet: the path's, up to their task errors (a
        # relaxed tilt, the tolerance); a target P·exp6(ε) is met where e = log6(F⁻¹T) = ε
        e_a, e_b = task.error(q_a, A), task.error(q_b, B)
        st = self.settings
        for e in (e_a, e_b):  # only a configuration that meets its waypoint says what the path demands
            if np.linalg.norm(e[:3]) > st.tol_position + 1e-9 or np.linalg.norm(e[3:]) > (
                st.tol_orientation + st.relax_tolerance + 1e-9
            ):
                return False

        def follow(q: np.ndarray, ta: float, tb: float, depth: int) -> np.ndarray | None:
            g = q.copy()
            g[n:] = q_a[n:] + tb * (q_b[n:] - q_a[n:])
            target = A * pin.exp6(tb * twist) * pin.exp6((1.0 - tb) * e_a + tb * e_b)
            g, ok, _ = solve_ik(task, g, target, CONTINUITY_ITERATIONS, CONTINUITY_IK)
            if ok and float(np.abs(g[:n] - q[:n]).max()) <= allowed:
                return g
            if depth == 0:
                return None
            mid = follow(q, ta, 0.5 * (ta + tb), depth - 1)
            return None if mid is None else follow(mid, 0.5 * (ta + tb), tb, depth - 1)

        end = follow(q_a, 0.0, 1.0, CONTINUITY_DEPTH)
        return end is not None and float(np.abs(end[:n] - q_b[:n]).max()) <= st.max_joint_step

    def _prismatic(self, name: str) -> bool:
        tool = self.task.tool
        return bool(tool.prismatic[list(tool.joint_names).index(name)])

    @staticmethod
    def _failure(r: WaypointRecord, kind: FailureKind, value: float, threshold: float, quantity: Quantity,
                 where: str) -> Failure:
        return Failure(kind, r.index, round(r.s_mm, 3), value, threshold, quantity, where)


class _PathRun:
    """One start integrated along the path, resumable: :meth:`advance` may stop after a failing waypoint.

    Seeding (the closed loop from the start to the first waypoint) happens on construction.
    """

    def __init__(
        self,
        integ: NullSpaceIntegrator,
        poses: list[pin.SE3],
        s_mm: np.ndarray,
        q_start: np.ndarray,
        qv_seeds: list[np.ndarray],
    ) -> None:
        self.integ = integ
        self.poses = poses
        self.s_mm = s_mm
        st = integ.settings
        self.q = integ.seed(poses[0], q_start, qv_seeds)
        self.seed_q = self.q.copy()
        self.relax_ok = bool(st.relax_rows) and st.relax_tolerance > 0
        self.relaxed = False
        self.records: list[WaypointRecord] = []
        self.adaptations: list[dict] = []
        self.Q = np.zeros((len(poses), integ.dof))
        self.raw: list[Failure] = []
        self.next = 0  # the next waypoint to integrate

    @property
    def finished(self) -> bool:
        return self.next >= len(self.poses)

    @property
    def failing(self) -> bool:
        return bool(self.raw)

    def advance(self, stop_at_failure: bool, until: int | None = None) -> None:
        """Integrate waypoint after waypoint to the end (or through waypoint ``until``), or up to
        and including the first failing one."""
        integ, st = self.integ, self.integ.settings
        poses, s_mm = self.poses, self.s_mm
        q, relaxed = self.q, self.relaxed
        ref = integ.reference
        end = len(poses) if until is None else min(len(poses), until + 1)
        while self.next < end:
            i = self.next
            P = poses[i]
            moving = None  # the objective acting in the last sub-step towards this waypoint (metrics)
            k = 1
            if i > 0:
                prev = poses[i - 1]
                dp = np.linalg.norm(P.translation - prev.translation)
                dR = pin.log3(prev.rotation.T @ P.rotation)
                k = max(1, math.ceil(dp / st.step), math.ceil(np.linalg.norm(dR) / st.step_angle))
                for j in range(1, k + 1):
                    a = j / k
                    Pa = pin.SE3(
                        prev.rotation @ pin.exp3(a * dR),
                        (1.0 - a) * prev.translation + a * P.translation,
                    )
                    q_ref = None if ref is None else ref((1.0 - a) * s_mm[i - 1] + a * s_mm[i])
                    q, _, moving = integ.step(q, Pa, relaxed, q_ref=q_ref)
            budget = k if st.correction_null_steps == "sub_steps" else None
            q_ref = None if ref is None else ref(float(s_mm[i]))
            q, ev, it, fixing = integ.converge(q, P, st.max_iterations, relaxed, null_steps=budget, q_ref=q_ref)
            active = fixing if fixing is not None and fixing.criticality > 0.0 else moving
            margins = integ.measure(q, ev)
            # on-line adaptation (paper §4): relax the tolerated orientation components
            # while the most critical objective cannot be held, restore them when possible
            if self.relax_ok:
                worst = max((m.criticality for m in margins.values()), default=0.0)
                tilt = float(np.linalg.norm(ev.error[list(st.relax_rows)]))
                if not relaxed and worst >= 1.0:
                    relaxed = True
                    self.adaptations.append({"waypoint": i, "s_mm": float(s_mm[i]), "event": "relax"})
                    q, ev, it2, _ = integ.converge(q, P, st.max_iterations, True, null_steps=budget)
                    it += it2
                    margins = integ.measure(q, ev)
                elif relaxed and ((worst < 0.5 and tilt < 0.1 * st.relax_tolerance) or tilt > st.relax_tolerance):
                    relaxed = False
                    self.adaptations.append({"waypoint": i, "s_mm": float(s_mm[i]), "event": "restore"})
                    q, ev, it2, _ = integ.converge(q, P, st.max_iterations, False, null_steps=budget)
                    it += it2
                    margins = integ.measure(q, ev)
            tilt_err = float(np.linalg.norm(ev.error[list(st.relax_rows)])) if st.relax_rows else 0.0
            self.Q[i] = q
            rec = WaypointRecord(
                index=i,
                s_mm=float(s_mm[i]),
                q=q.copy(),
                position_error=ev.position_error,
                orientation_error=ev.orientation_error,
                iterations=it,
                margins=margins,
                active=active.name if active is not None and active.criticality > 0 else "",
                relaxed=relaxed,
                tilt_error=tilt_err,
            )
            self.records.append(rec)
            found = integ.waypoint_failures(rec, self.Q[i - 1] if i else None, q)
            self.raw += found
            self.next = i + 1
            if integ.on_waypoint is not None:
                integ.on_waypoint(i, len(poses), float(s_mm[i]))
            if found and stop_at_failure:
                break
        self.q, self.relaxed = q, relaxed

    def restore(self, waypoint: int) -> None:
        """Go back to the state just before ``waypoint`` was integrated (deterministic: the run
        from there is the same as if it had never gone further)."""
        b = max(0, min(waypoint, self.next))
        if b == 0:
            self.q, self.relaxed = self.seed_q.copy(), False
        else:
            self.q, self.relaxed = self.Q[b - 1].copy(), self.records[b - 1].relaxed
        self.records = self.records[:b]
        self.raw = [f for f in self.raw if f.waypoint < b]
        self.adaptations = [a for a in self.adaptations if a["waypoint"] < b]
        self.Q[b:] = 0.0
        self.next = b

    def failing_from(self, waypoint: int) -> bool:
        """Does a waypoint at or after ``waypoint`` fail?"""
        return any(f.waypoint >= waypoint for f in self.raw)

    def result(self) -> IntegrationResult:
        """The run so far (the whole path once :attr:`finished`)."""
        return IntegrationResult(
            q=self.Q[: self.next].copy(),
            records=list(self.records),
            failures=merge_failures(list(self.raw)),
            steps=0,
            seconds=0.0,
            seed_q=self.seed_q,
            adaptations=list(self.adaptations),
        )
