"""The two stages of redundancy resolution for one job: global search, local integration.

The local stage is the paper's method (:mod:`trajgen.solve.integrator`): gradient projection in the
null space from a start, tracking the path exactly and optimising the margins continuously.
The global stage (:mod:`trajgen.solve.corridor`) samples the redundancy over the whole path and
finds a corridor of configurations within the limits, or says at its resolution that none
exists. It has two levels: the **sparse** corridor search (:mod:`trajgen.solve.corridor.search`:
layers at every k-th waypoint, cheap where the path leaves room; skipped where it would be as dense as
the path, a raster's pass ends) and the **dense** beam over every waypoint
(:mod:`trajgen.solve.corridor.beam`), whose corridor is a motion through every waypoint that meets the
waypoint checks. How the stages combine is ``optimize.global_search``:

``auto`` (default)
    The local stage from its starts (home, the flange-roll seeds). If it converges, that is
    the result and the global stage costs nothing. If not, the starts again with the null-space
    gain × 4 and × 8 on the whole path; then the sparse corridor, which the local stage starts on
    and follows (the corridor as its lowest-priority task, with automatic recovery on failing
    stretches); then the dense beam, which the local stage follows in the same way, and whose motion
    is the job's when following it fails (``corridor_motion``). Where the beam finds no motion, the
    verdict is ``infeasible`` (the failure says where and which check limits it).
``always``
    The global stage first (sparse, then dense), then the local starts.
``off``
    The local stage alone (with automatic recovery when its starts fail).

The verdict ``diagnosis`` separates the two ways of failing: ``infeasible`` (no corridor:
move the tool, change the grip or the mount) and ``solver`` (a corridor exists but no motion along it
passed the checks: report a defect); ``unsearched`` when the global stage was off.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from trajgen.failures import Failure, merge_failures
from trajgen.solve.corridor import Corridor, search_corridor, search_levels
from trajgen.solve.corridor.beam import search_beam
from trajgen.solve.integrator import IntegrationResult, WaypointRecord

#: Criticalities at which the objectives take over from the corridor, tried in turn when
#: following fails (1: only at their thresholds; lower: earlier, with more margin).
FOLLOW_YIELDS = (1.0, 0.8, 0.6)

#: Factors on the null-space gain for whole-path retries of the local stage.
WHOLE_PATH_GAINS = (4.0, 8.0)

#: Local starts integrated along the whole path for the metrics of an ``infeasible`` verdict (the
#: global stage decided it; the farthest start's run is the diagnosis, not the best of all starts).
DIAGNOSIS_STARTS = 1


@dataclass
class PlanOutcome:
    """The chosen integration, the corridor (if the search ran) and what the stages cost."""

    result: IntegrationResult
    corridor: Corridor | None
    stage: str  # local | recovered | corridor | global_only | none
    diagnosis: str  # "" (converged) | infeasible | solver | unsearched (global_search off)
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def failures(self) -> list[Failure]:
        if self.diagnosis == "infeasible" and self.corridor is not None:
            return self.corridor.failures
        return self.result.failures

    def summary(self) -> dict:
        """report.json's ``global_search`` entry."""
        out: dict = {"stage": self.stage, "diagnosis": self.diagnosis}
        if self.corridor is not None:
            out["corridor"] = self.corridor.summary()
        return out


def plan(setup, mode: str | None = None, on_stage: Callable[[str], None] | None = None) -> PlanOutcome:
    """Run the stages for one job (``setup``: :class:`trajgen.inputs.build.Setup`); ``on_stage`` is told
    each stage as it starts (the keys of ``timings``: local, stronger, corridor, follow, recover)."""
    integ = setup.integrator
    mode = mode or setup.cell.optimize.global_search
    starts = [setup.robot.home, *setup.robot_seeds]
    timings: dict[str, float] = {}

    @contextmanager
    def timed(key: str):
        """Wall time of a stage, added to ``timings[key]`` (each stage counted once)."""
        if on_stage is not None:
            on_stage(key)
        t = time.perf_counter()
        try:
            yield
        finally:
            timings[key] = timings.get(key, 0.0) + time.perf_counter() - t

    def starts_run(finish_failed: bool, finish_at_most: int | None = None) -> IntegrationResult | None:
        return integ.run(setup.poses, setup.s_mm, setup.robot.home, setup.qv_seeds, setup.robot_seeds,
                         finish_failed=finish_failed, finish_at_most=finish_at_most)

    def local(finish_failed: bool = True, finish_at_most: int | None = None) -> IntegrationResult | None:
        """The local stage from its starts; ``finish_failed=False``: None when no start converges
        (each start stops at its first failing waypoint, which is cheap); ``finish_at_most``: the
        diagnosis from that many starts (the farthest)."""
        with timed("local"):
            return starts_run(finish_failed, finish_at_most)

    def stronger() -> IntegrationResult | None:
        """The local starts again with each of :data:`WHOLE_PATH_GAINS` times the null-space gain
        (a light virtual joint that drifts along the whole path needs the stronger gain from the
        start, not only where it fails); each start stops at its first failure. The first run
        that converges, else None."""
        with timed("stronger"):
            for g in WHOLE_PATH_GAINS:
                with integ.overridden({"null_gain": g}):
                    res = starts_run(finish_failed=False)
                if res is not None:
                    res.adaptations.insert(0, {"waypoint": 0, "s_mm": 0.0, "event": "recover",
                                               "cause": "whole path", "settings": {"null_gain": g}})
                    return res
        return None

    def follow(c: Corridor, yields: tuple[float, ...]) -> IntegrationResult:
        """Follow the corridor; when that fails, again with the objectives taking over earlier
        (at each of ``yields``); the first converged run, else the one with the fewest failing
        waypoints."""
        q0 = c.q[0]
        best = None
        with timed("follow"):
            for y in yields:
                with integ.overridden({"reference_yield": y}):
                    res = integ.run_recovering(setup.poses, setup.s_mm, q0[: integ.n], [q0[integ.n :]],
                                               reference=c.reference)
                if best is None or _fewer_failures(res, best):
                    best = res
                if res.converged:
                    break
        assert best is not None
        return best

    def sparse() -> tuple[Corridor | None, IntegrationResult | None]:
        """The sparse corridor where it is coarser than the path (:func:`search_levels`) and its
        following: (corridor, run), (corridor, None) when none was found, or (None, None)."""
        if "coarse" not in search_levels(setup.poses, tool=setup.tool):
            return None, None
        with timed("corridor"):
            c = search_corridor(integ, setup.poses, setup.s_mm, starts, level="coarse")
        return (c, follow(c, FOLLOW_YIELDS)) if c.found else (c, None)

    def dense() -> PlanOutcome:
        """The dense beam; its following, else its motion; else the verdict."""
        with timed("corridor"):
            c = search_beam(integ, setup.poses, setup.s_mm, starts)
        if not c.found:
            # the verdict; the local start that got farthest, along the whole path, carries the metrics
            diagnosis = local(finish_failed=True, finish_at_most=DIAGNOSIS_STARTS)
            assert diagnosis is not None
            return PlanOutcome(diagnosis, c, "none", "infeasible", timings)
        res = follow(c, FOLLOW_YIELDS[:1])
        if res.converged:
            return PlanOutcome(res, c, "corridor", "", timings)
        with timed("follow"):
            motion = interpolated(integ, setup.poses, setup.s_mm, c)
        if motion.converged:
            motion.adaptations.append({"waypoint": 0, "s_mm": 0.0, "event": "corridor_motion",
                                       "cause": "following failed", "level": "dense"})
            return PlanOutcome(motion, c, "corridor", "", timings)
        return PlanOutcome(res if _fewer_failures(res, motion) else motion, c, "none", "solver", timings)

    def recover() -> IntegrationResult:
        """The local stage from home with automatic recovery (the whole path: a diagnosis)."""
        with timed("recover"):
            return integ.run_recovering(setup.poses, setup.s_mm, setup.robot.home, setup.qv_seeds)

    def local_first() -> PlanOutcome | None:
        """The local starts, then the whole-path gain retries: the outcome if one converges."""
        quick = local(finish_failed=False)
        if quick is not None:
            return PlanOutcome(quick, None, "local", "", timings)
        strong = stronger()
        if strong is not None:
            return PlanOutcome(strong, None, "recovered", "", timings)
        return None

    def global_first() -> PlanOutcome:
        """The sparse corridor and its following, then the dense beam (its following or its motion)."""
        c, res = sparse()
        if res is not None and res.converged:
            return PlanOutcome(res, c, "corridor", "", timings)
        return dense()

    if mode == "global_only":
        # the global stage alone, no local integration: the dense beam's motion, checked
        with timed("corridor"):
            c = search_beam(integ, setup.poses, setup.s_mm, starts)
        if c.found:
            res = interpolated(integ, setup.poses, setup.s_mm, c)
            return PlanOutcome(res, c, "global_only", "" if res.converged else "solver", timings)
        return PlanOutcome(interpolated_home(integ, setup), c, "none", "infeasible", timings)

    if mode == "off":
        done = local_first()
        if done is not None:
            return done
        rec = recover()
        return PlanOutcome(rec, None, "recovered" if rec.converged else "none",
                           "" if rec.converged else "unsearched", timings)

    if mode == "always":
        out = global_first()
        if out.result.converged:
            return out
        loc = local()
        assert loc is not None
        if loc.converged:
            return PlanOutcome(loc, out.corridor, "local", "", timings)
        return out

    # auto: the local stage's starts (stopping at their first failure), a stronger null-space gain
    # on the whole path, then the global stage. (The corridor first was faster on the robustness
    # suite's median job, but on the bundled spray raster — 1,200 waypoints — the whole-path gain
    # converges at a fraction of the global stage's cost.)
    done = local_first()
    if done is not None:
        return done
    return global_first()


def interpolated(integ, poses, s_mm, c: Corridor) -> IntegrationResult:
    """The corridor alone as the joint motion (linear in s between its configurations), with the
    convergence checks of every waypoint: what a planning-graph method without the local stage
    would execute. It meets the path exactly only at the corridor's own waypoints."""
    t = time.perf_counter()
    Q = c.interpolate(s_mm)
    records, raw = [], []
    for i, (P, q) in enumerate(zip(poses, Q, strict=True)):
        if integ.on_target is not None:
            integ.on_target(P)
        ev = integ.task.evaluate(q, P)
        rec = WaypointRecord(i, float(s_mm[i]), q.copy(), ev.position_error, ev.orientation_error, 0,
                             integ.measure(q, ev), "", False)
        records.append(rec)
        raw += integ.waypoint_failures(rec, Q[i - 1] if i else None, q)
    return IntegrationResult(Q, records, merge_failures(raw), 0, time.perf_counter() - t, Q[0].copy(), [])


def interpolated_home(integ, setup) -> IntegrationResult:
    """No corridor: home held at every waypoint (only for the metrics of a failed baseline)."""
    q = np.concatenate([setup.robot.home, setup.tool.neutral()])
    c = Corridor(True, [0], np.array([0.0]), q[None, :], [])
    return interpolated(integ, setup.poses, setup.s_mm, c)


def _fewer_failures(a: IntegrationResult, b: IntegrationResult) -> bool:
    """Is run a better diagnosis than run b (fewer failing waypoints)?"""
    fa = sum(f.count for f in a.failures)
    fb = sum(f.count for f in b.failures)
    return fa < fb
