"""The dense level of the global stage: a beam over every waypoint of the path.

The corridor search's layers (:mod:`trajgen.solve.corridor.search`) are sparse — every k-th waypoint, the
virtual joints held at grid values along each track — so that it is cheap where the path leaves room.
Where it does not, a motion that exists can fall between them: the joints may have to move further between
two layers than the edges allow (near a wrist singularity), a track held at one place on the tool may leave
a joint limit or come close to an obstacle between the layers, and the corridor refined at every waypoint
is checked only where the layers were. This level looks at **every waypoint**, in the augmented joint space
(robot + virtual joints), and keeps the configurations that meet the waypoint rules there (DESIGN.md §3)::

    beam_0   = IK at waypoint 0 from the starts, at every cell of the virtual-joint grid
    beam_i   = the best ``width`` of { child(c) : c ∈ beam_{i−1} } that pass the checks at waypoint i

A configuration's children at waypoint i are solved from it (continuation): every joint free (the virtual
ones cheap, so that they move first), the virtual joints held, the virtual joints moved a small step
either way (along one direction of their space, drawn from a seeded stream), a free roll turned by the
frame's turn about the normal (a raster's pass end), and for a redundant arm two steps along its
self-motion. A child passes when it meets the waypoint, lies within the joint limits (virtual ones too),
has ``manipulability_min`` and ``clearance_min`` (the job's own monitors) and steps no robot joint further
from its parent than the discontinuity check allows, or makes a step the check's continuation shows is
the path's own motion (:meth:`trajgen.solve.integrator.NullSpaceIntegrator.continuous`). The beam is
ranked by joint travel plus the squared criticalities of the margins, and spread out over the postures
(:meth:`BeamSearch._select`): first the cheapest configuration of every posture family (configurations
at least ``spreads[0]`` apart in some joint), then those at least ``spreads[1]`` apart, then the rest. The
cost is summed along the path, so that without the first pass one family whose members are cheap and
many fills the beam and a family that is dearer now but the only one through a later stretch is dropped
(case 15 of the robustness suite at seed 27: a PA-10 brushing a boot's upper, whose only motion past
waypoint 54 keeps its wrist a half turn from the one the cheaper family takes).

Where the beam dies, it goes back (``retreat`` waypoints) and runs that stretch wider, selecting again from
the candidates kept at the waypoint it went back to, then narrows once past (:meth:`BeamSearch.run`): the
hard stretches of a path are searched wide, the rest at the narrow beam's cost.

The beam that reaches the last waypoint gives a motion through every waypoint (a :class:`Corridor` with a
configuration at each), which the local stage follows or which is the motion itself
(:mod:`trajgen.solve.plan`). Where the widest beam dies, the verdict is ``infeasible`` at that waypoint, with the
check that refused most children there. Deterministic, and bounded: at most ``solves_per_node`` IK solves
per configuration of the beam and waypoint.

``bench/witness.py`` (the robustness suite's denominator) is a beam search too, written apart from this
one: it shares none of its code (only the models), searches wider, and its motions are checked by rules
derived again from the models.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin

from trajgen.failures import Failure, FailureKind, Quantity
from trajgen.solve.corridor.search import Corridor, CorridorSettings, absorb_rolls, free_rolls, virtual_grid
from trajgen.solve.ik import dls
from trajgen.solve.objectives.base import StepContext


@dataclass(frozen=True)
class BeamSettings:
    """Widths, steps and budgets of the dense level (SI: rad, m)."""

    widths: tuple[int, ...] = (6, 16, 40)  # the beam's width, and the wider ones taken where it dies
    retreat: int = 40  # waypoints back from where the beam died that a wider beam starts (× 2 per level)
    virtual_step: float = math.radians(2.0)  # a child's step of an angular virtual joint
    virtual_step_length: float = 2e-3  # … of a prismatic one (m)
    self_motion: float = math.radians(3.0)  # a redundant arm's self-motion step (the largest joint's)
    spreads: tuple[float, ...] = (math.radians(30.0), math.radians(6.0))  # kept first: configurations
    # this far (the largest joint difference) from every one kept, pass by pass: a family, a spread
    duplicate: float = math.radians(0.5)  # closer than this in every joint: the same configuration
    limit_inset: float = math.radians(0.05)  # a configuration this far inside every limit at least
    ik_iterations: int = 12  # a child's solve from its parent
    start_iterations: int = 80  # a solve from a start at the first waypoint
    random_starts: int = 4  # seeded random robot configurations per grid cell at the first waypoint
    solves_per_node: int = 10  # IK solves per configuration kept and waypoint: a beam's budget
    seed: int = 30103


class _Refusals:
    """Why the children at one waypoint were refused: per (check, culprit) how many, and the best value
    any of them reached (the largest margin: the least violation)."""

    def __init__(self) -> None:
        self.seen: dict[tuple[FailureKind, str], list] = {}

    def add(self, kind: FailureKind, where: str, value: float = 0.0, threshold: float = 0.0,
            quantity: Quantity = Quantity.NUMBER) -> None:
        cur = self.seen.get((kind, where))
        if cur is None:
            self.seen[(kind, where)] = [1, value, threshold, quantity]
        else:
            cur[0] += 1
            cur[1] = max(cur[1], value)

    def __bool__(self) -> bool:
        return bool(self.seen)

    def main(self) -> tuple[FailureKind, str, float, float, Quantity]:
        """The check that refused most children (ties: the first in order), with its best value."""
        (kind, where), (_, value, thr, qty) = max(self.seen.items(), key=lambda kv: kv[1][0])
        return kind, where, value, thr, qty

    def counts(self) -> dict[str, int]:
        return {f"{k.value}{':' + w if w else ''}": v[0] for (k, w), v in sorted(self.seen.items())}


@dataclass
class _Node:
    q: np.ndarray
    cost: float
    parent: int  # index in the previous waypoint's beam (−1 at the first)
    jump: float = 0.0  # the largest robot-joint step from the parent
    start: np.ndarray | None = None  # the parent's configuration


class BeamSearch:
    """The dense level over one job's path (the integrator supplies task, monitors, rules)."""

    def __init__(self, integ, settings: BeamSettings | None = None) -> None:
        self.integ = integ
        self.task = integ.task
        self.st = settings or BeamSettings()
        self.n, self.dof = integ.n, integ.dof
        rob, tool = self.task.robot, self.task.tool
        mons = {m.name: m for m in integ.monitors}
        self.joint_limits = mons.get("joint_limits")
        self.clearance = mons.get("clearance")
        self.singularity = mons.get("singularity")
        inset = np.concatenate([np.full(self.n, self.st.limit_inset),
                                np.where(np.array(tool.prismatic, dtype=bool), 1e-5, self.st.limit_inset)])
        self.lower = np.concatenate([rob.lower, tool.lower]) + inset
        self.upper = np.concatenate([rob.upper, tool.upper]) - inset
        self.rolls = self.n + free_rolls(tool)
        self.vstep = np.where(np.array(tool.prismatic, dtype=bool), self.st.virtual_step_length,
                              self.st.virtual_step) if tool.n else np.zeros(0)
        self.tol = CorridorSettings()  # the corridor's IK tolerances and stall rule
        self.weights = np.concatenate([np.ones(self.n), np.full(tool.n, 0.05)])
        self.solves = 0
        self.checks = 0
        self.widened: list[tuple[int, int]] = []  # (waypoint where the beam died, the width taken there)

    # -- solves --------------------------------------------------------------------------
    def _held(self, q: np.ndarray, P: pin.SE3, iterations: int) -> np.ndarray | None:
        """IK on the robot joints, q_v held (the corridor's DLS)."""
        self.solves += 1
        q, ok, _, _ = dls(self.task, q, P, iterations, self.tol, evaluation=False)
        return q if ok else None

    def _free(self, q: np.ndarray, P: pin.SE3, iterations: int) -> np.ndarray | None:
        """IK on every joint, minimum norm with the virtual joints cheap (weights), each step kept inside
        the virtual joints' ranges: Δq = W⁻¹Jᵀ(J W⁻¹Jᵀ + λ²I)⁻¹ e."""
        self.solves += 1
        n, tol = self.n, self.tol
        lo, hi = self.lower[n:], self.upper[n:]
        q = q.copy()
        for _ in range(iterations):
            ev = self.task.evaluate(q, P)
            if ev.position_error <= tol.ik_position_tol and ev.orientation_error <= tol.ik_orientation_tol:
                return q
            J = ev.jacobian / self.weights
            A = J @ ev.jacobian.T
            A.flat[::7] += 1e-6 + 1e-2 * float(ev.error @ ev.error)
            dq = J.T @ np.linalg.solve(A, ev.error)  # J = −∂e/∂q: the step removes e
            big = float(np.abs(dq).max())
            if big > 0.3:
                dq *= 0.3 / big
            q += dq
            q[n:] = np.clip(q[n:], lo, hi)
        ev = self.task.evaluate(q, P)
        ok = ev.position_error <= tol.ik_position_tol and ev.orientation_error <= tol.ik_orientation_tol
        return q if ok else None

    # -- checks --------------------------------------------------------------------------
    def _cheap(self, q: np.ndarray, P: pin.SE3, why: _Refusals) -> float | None:
        """The checks at q that cost little (limits, manipulability): their share of the cost
        (criticality²), or None with the refusing check counted in ``why``."""
        n = self.n
        inside = np.minimum(q - self.lower, self.upper - q)
        if inside.min() < 0.0:
            j = int(np.argmin(inside))
            names = [*self.task.robot.joint_names, *self.task.tool.joint_names]
            prismatic = j >= n and bool(self.task.tool.prismatic[j - n])
            margin = float(inside[j]) + (1e-5 if prismatic else self.st.limit_inset)  # to the limit itself
            qty = Quantity.JOINT_LENGTH if prismatic else Quantity.ANGLE
            why.add(FailureKind.JOINT_LIMIT, names[j], margin, 0.0, qty)
            return None
        crit = 0.0 if self.joint_limits is None else self.joint_limits.criticality(q) ** 2
        if self.singularity is not None:
            if self.integ.on_target is not None:
                self.integ.on_target(P)
            rob = self.task.robot
            if getattr(self.singularity, "wrist_only", False):
                ctx = StepContext(q=q, n=n, robot=rob, need_gradient=False)
            else:
                ev = self.task.evaluate(q, P)
                ctx = StepContext(q=q, n=n, robot=rob, jacobian=ev.jacobian, extra={"eval": ev}, need_gradient=False)
            v = self.singularity.evaluate(ctx)
            if v.margin < self.integ.settings.manipulability_min:
                why.add(FailureKind.SINGULARITY, v.where, v.margin, v.threshold, Quantity.NUMBER)
                return None
            crit += min(v.criticality, 4.0) ** 2
        return crit

    def _clear(self, q: np.ndarray, why: _Refusals) -> float | None:
        """The clearance check at q (the job's monitor, stopping at the first pair below clearance_min):
        its criticality², or None."""
        if self.clearance is None:
            return 0.0
        self.checks += 1
        st = self.integ.settings
        ctx = StepContext(q=q, n=self.n, robot=self.task.robot, need_gradient=False, need_value=False)
        v, _ = self.clearance.screen(ctx, st.clearance_min)
        if v.margin < st.clearance_min:
            why.add(FailureKind.COLLISION, v.where, v.margin, st.clearance_min, Quantity.LENGTH)
            return None
        return min(v.criticality, 4.0) ** 2

    def _allowed(self, i: int) -> float:
        """The discontinuity check's allowance from waypoint i − 1 to i (with its tolerance)."""
        integ, st = self.integ, self.integ.settings
        allowed = st.max_joint_step
        if integ.turn_allowance is not None:
            allowed += float(integ.turn_allowance[i])
        return allowed

    # -- the beam ------------------------------------------------------------------------
    def _select(self, cands: list[_Node], width: int, i: int, why: _Refusals) -> list[_Node]:
        """The cheapest ``width`` candidates that pass the dear checks, spread out: in cost order, pass by
        pass those at least ``spreads[k]`` from every one kept (the first pass: one of each posture
        family; the last: all that remain), duplicates merged into the cheapest, each checked
        for clearance and, where it steps further than the allowance, by the discontinuity check's
        continuation (:meth:`NullSpaceIntegrator.continuous`) — only as many as the beam takes."""
        cands.sort(key=lambda c: c.cost)
        kept: list[_Node] = []
        kept_q: list[np.ndarray] = []
        tried = np.zeros(len(cands), dtype=bool)
        allowed = self._allowed(i) if i else 0.0
        tol = self.integ.settings.tol_orientation
        for spread in (*self.st.spreads, 0.0):
            for k, c in enumerate(cands):
                if len(kept) >= width:
                    return kept
                if tried[k]:
                    continue
                if kept_q:
                    d = float(np.abs(np.array(kept_q) - c.q).max(axis=1).min())
                    if d < self.st.duplicate:
                        tried[k] = True
                        continue
                    if d < spread:
                        continue
                tried[k] = True
                if c.parent >= 0 and c.jump > allowed + tol and not self.integ.continuous(c.start, c.q, i, allowed):
                    why.add(FailureKind.DISCONTINUITY, "posture change", -c.jump, allowed, Quantity.ANGLE)
                    continue
                crit = self._clear(c.q, why)
                if crit is None:
                    continue
                kept.append(replace(c, cost=c.cost + crit))  # (the candidate unchanged: a wider beam may select it)
                kept_q.append(c.q)
        return kept

    def _first(self, P: pin.SE3, starts: list[np.ndarray], why: _Refusals) -> list[_Node]:
        st, n = self.st, self.n
        tool = self.task.tool
        rob = self.task.robot
        cells, _ = virtual_grid(tool.lower, tool.upper, tuple(tool.prismatic), self.tol)
        rng = np.random.default_rng(st.seed)
        out: list[_Node] = []
        for qv in cells:
            qv = np.clip(qv, self.lower[n:], self.upper[n:])
            seeds = [np.clip(s, rob.lower, rob.upper) for s in starts]
            seeds += [rob.lower + (rob.upper - rob.lower) * rng.random(n) for _ in range(st.random_starts)]
            for qr in seeds:
                q = self._held(np.concatenate([qr, qv]), P, st.start_iterations)
                if q is None:
                    why.add(FailureKind.UNREACHABLE, "")
                    continue
                crit = self._cheap(q, P, why)
                if crit is not None:
                    out.append(_Node(q, crit, -1))
        return out

    def _children(self, q: np.ndarray, Pa: pin.SE3, P: pin.SE3, rng: np.random.Generator) -> list[np.ndarray]:
        """Solutions at P from the parent q (at Pa): see the module docstring."""
        st, n, nv = self.st, self.n, self.task.tool.n
        out = []
        for solve, start in ((self._free, q), (self._held, q)):
            r = solve(start, P, st.ik_iterations)
            if r is not None:
                out.append(r)
        if nv:
            d = np.ones(1) if nv == 1 else rng.normal(size=nv)
            d = d / float(np.abs(d).max())
            for sgn in (1.0, -1.0):
                s = q.copy()
                s[n:] = np.clip(s[n:] + sgn * d * self.vstep, self.lower[n:], self.upper[n:])
                r = self._held(s, P, st.ik_iterations)
                if r is not None:
                    out.append(r)
        if self.rolls.size:
            r = self._held(absorb_rolls(self.task, q, P, self.rolls), P, st.ik_iterations)
            if r is not None:
                out.append(r)
        if n > 6:
            J = self.task.evaluate(q, Pa).jacobian[:, :n]
            d = np.linalg.svd(J)[2][-1]
            d = d / float(np.abs(d).max())
            for sgn in (1.0, -1.0):
                s = q.copy()
                s[:n] += sgn * st.self_motion * d
                r = self._held(s, P, st.ik_iterations)
                if r is not None:
                    out.append(r)
        return out

    def _expand(self, beam: list[_Node], Pa: pin.SE3, P: pin.SE3, rng: np.random.Generator,
                why: _Refusals) -> list[_Node]:
        """The children at P of every configuration of ``beam`` that pass the cheap checks."""
        n = self.n
        flip = math.radians(60.0)  # a step this large is a posture change, not tried as the path's motion
        cands: list[_Node] = []
        for k, node in enumerate(beam):
            for q in self._children(node.q, Pa, P, rng):
                step = q[:n] - node.q[:n]
                jump = float(np.abs(step).max())
                if jump > flip:
                    why.add(FailureKind.DISCONTINUITY, "posture change", -jump, flip, Quantity.ANGLE)
                    continue
                crit = self._cheap(q, P, why)
                if crit is None:
                    continue
                cands.append(_Node(q, node.cost + float(step @ step) + crit, k, jump, node.q))
        return cands

    def run(self, poses: list[pin.SE3], s_mm: np.ndarray, starts: list[np.ndarray]
            ) -> tuple[np.ndarray | None, int, _Refusals]:
        """The beam along the path: (the motion N × dof or None, the farthest waypoint reached, the
        refusals counted where it died there).

        The beam is ``widths[0]`` wide. Where it dies, at waypoint i, it goes back ``retreat`` waypoints
        (× 2 at each level) and runs again from there ``widths[1]`` wide — from the candidates kept at
        that waypoint, so the wider beam starts with more than the narrow one kept — through i and as
        far again; then narrow again. Where the wider beam dies too, the next width, and so on: a
        hard stretch is searched wide, the rest of the path at the narrow beam's cost. The verdict
        comes when the widest beam dies, or when the IK solves exceed the budget (``solves_per_node``
        × the widest width × the waypoints)."""
        widths = self.st.widths
        why = _Refusals()
        first = self._first(poses[0], starts, why)
        cands_at: list[list[_Node]] = [first]  # each waypoint's candidates: a wider beam selects from them again
        layers = [self._select(first, widths[0], 0, why)]
        if not layers[0]:
            return None, -1, why
        rng = np.random.default_rng(self.st.seed)
        budget = self.solves + self.st.solves_per_node * widths[-1] * len(poses)
        best, best_why = 0, why
        level, wide_until, i = 0, -1, 1
        while i < len(poses):
            if i > wide_until:
                level = 0
            why = _Refusals()
            cands = self._expand(layers[-1], poses[i - 1], poses[i], rng, why)
            beam = self._select(cands, widths[level], i, why) if self.solves <= budget else []
            if beam:
                cands_at.append(cands)
                layers.append(beam)
                i += 1
                continue
            if i - 1 >= best:
                best, best_why = i - 1, why
            if level + 1 >= len(widths) or self.solves > budget:
                return None, best, best_why
            level += 1
            self.widened.append((i, widths[level]))
            reach = self.st.retreat * 2 ** (level - 1)
            back = max(0, i - reach)
            wide_until = i + reach
            del layers[back:]
            del cands_at[back + 1 :]
            layers.append(self._select(cands_at[back], widths[level], back, _Refusals()))
            if not layers[-1]:
                return None, best, best_why
            i = back + 1
        Q = np.empty((len(poses), self.dof))
        k = 0
        for i in range(len(poses) - 1, -1, -1):
            Q[i] = layers[i][k].q
            k = layers[i][k].parent
        return Q, len(poses) - 1, _Refusals()


def _continuous_rolls(R: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """The free rolls of a motion (columns of R, one row per waypoint) continuous along it, inside
    their ranges where they can be: a roll turned by a whole turn is the same contact, so each
    waypoint's value is taken a whole turn from the beam's where that makes the steps small, and the
    whole column is shifted by the whole turn (0 first, then ±1, ±2) that keeps it inside the range.
    A roll that winds further than its range allows keeps the beam's own values, each inside the
    range: a turn apart where it wraps, which moves no robot joint (seed 26's case 19: a UR5's
    roller, phi in [−270°, 90°], wound 5° past −270° unwrapped, and every waypoint failed its limit)."""
    out = R.copy()
    turn = 2 * math.pi
    for j in range(R.shape[1]):
        u = R[:, j].copy()
        for k in range(1, len(u)):
            u[k] -= turn * np.round((u[k] - u[k - 1]) / turn)
        for m in (0, 1, -1, 2, -2):
            v = u + m * turn
            if v.min() >= lower[j] and v.max() <= upper[j]:
                out[:, j] = v
                break
    return out


def search_beam(integ, poses: list[pin.SE3], s_mm: np.ndarray, starts: list[np.ndarray],
                settings: BeamSettings | None = None) -> Corridor:
    """The dense level (see the module docstring): the beam of each width in turn until one reaches the
    last waypoint. A found corridor has a configuration at every waypoint; without one, an ``infeasible``
    failure where the widest beam died, naming the check that refused most children there."""
    t0 = time.perf_counter()
    search = BeamSearch(integ, settings)
    Q, reached, why = search.run(poses, s_mm, starts)
    stats = {"level": "dense", "widths": list(search.st.widths), "ik_solves": search.solves,
             "clearance_checks": search.checks, "widened": [list(w) for w in search.widened]}
    if Q is not None:
        Q[:, search.rolls] = _continuous_rolls(Q[:, search.rolls], search.lower[search.rolls],
                                               search.upper[search.rolls])
        stats["seconds"] = round(time.perf_counter() - t0, 3)
        return Corridor(True, list(range(len(poses))), np.asarray(s_mm, dtype=float), Q, [], stats)
    stats["seconds"] = round(time.perf_counter() - t0, 3)
    at = max(0, reached + 1)
    kind, where, value, thr, qty = why.main() if why else (FailureKind.UNREACHABLE, "", 0.0, 0.0, Quantity.NUMBER)
    s_at = round(float(s_mm[at]), 3)
    fail = Failure(FailureKind.INFEASIBLE, at, s_at, value, thr, qty, where, last_waypoint=at, last_s_mm=s_at,
                   worst_waypoint=at, count=1, limiting=kind)
    stats["reached"] = reached
    stats["refusals"] = why.counts()
    return Corridor(False, [at], np.array([float(s_mm[at])]), None, [fail], stats)
