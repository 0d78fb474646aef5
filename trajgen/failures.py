"""Why a job did not converge: :class:`Failure`, in SI units, converted for people only when written.

The integrator (the convergence checks of DESIGN.md §3), the corridor search (``infeasible``
stretches), the plan and the retimers (``timing``) make :class:`Failure` objects: values and
thresholds in metres, radians or plain numbers, with the :class:`Quantity` that says which.
:meth:`Failure.to_report` is the one conversion to the units of ``report.json`` (DESIGN.md §4.3:
mm, degrees), made by the job when it writes the report; the HTML report and the CLI read that
file. ``s_mm`` is the path parameter, the arc length along the path in mm as everywhere in
trajgen (DESIGN.md §3), not a measured quantity.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum


class FailureKind(str, Enum):
    """The kinds of DESIGN.md §4.3, in the order the report ranks them (a ``str``: it compares
    equal to its name)."""

    UNREACHABLE = "unreachable"
    JOINT_LIMIT = "joint_limit"
    COLLISION = "collision"
    SINGULARITY = "singularity"
    DISCONTINUITY = "discontinuity"
    TOLERANCE = "tolerance"
    INFEASIBLE = "infeasible"
    TIMING = "timing"  # the retiming failed (docs/deviations.md): the job's, not a waypoint's

    def __str__(self) -> str:
        return self.value


class Quantity(Enum):
    """What a failure's value measures, and so its unit in ``report.json``."""

    LENGTH = "mm"  # a distance in m (position error, clearance), reported in mm
    ANGLE = "deg"  # an angle in rad (orientation error, joint margin, joint jump), reported in degrees
    JOINT_LENGTH = "m"  # a prismatic joint's margin in m, reported in m like the joint values
    NUMBER = ""  # unitless (manipulability)

    def shown(self, value: float) -> float:
        """``value`` (SI) in the report's unit."""
        if self is Quantity.LENGTH:
            return value * 1e3
        if self is Quantity.ANGLE:
            return math.degrees(value)
        return value


#: the kinds whose value is worse when larger (the others: worse when smaller)
WORSE_IS_LARGER = frozenset({FailureKind.UNREACHABLE, FailureKind.TOLERANCE, FailureKind.DISCONTINUITY})


@dataclass
class Failure:
    """One failing waypoint, or a stretch of them (``last_waypoint`` set) that fail the same way.

    ``value`` is the worst value of the stretch (at ``worst_waypoint``) and ``threshold`` the
    limit it broke, both SI as ``quantity`` says; ``where`` the culprit (joint, body pair, ``tilt``).
    An ``infeasible`` stretch (the corridor search) names the constraint that limits it in
    ``limiting``.
    """

    kind: FailureKind
    waypoint: int
    s_mm: float
    value: float
    threshold: float
    quantity: Quantity
    where: str = ""
    last_waypoint: int | None = None
    last_s_mm: float | None = None
    worst_waypoint: int | None = None
    count: int = 1
    limiting: FailureKind | None = None

    def to_report(self) -> dict:
        """The ``report.json`` entry (DESIGN.md §4.3): mm and degrees, values rounded to 6 decimals.

        A ``timing`` failure (the retiming of the whole program, not a stretch of waypoints) has
        the short entry it always had: ``waypoint`` (0), ``kind``, ``value``, ``threshold``,
        ``where`` (what the retimer found)."""
        value = round(float(self.quantity.shown(self.value)), 6)
        threshold = round(float(self.quantity.shown(self.threshold)), 6)
        if self.kind is FailureKind.TIMING:
            return {"waypoint": self.waypoint, "kind": self.kind.value, "value": value, "threshold": threshold,
                    "where": self.where}
        last = self.waypoint if self.last_waypoint is None else self.last_waypoint
        last_s = self.s_mm if self.last_s_mm is None else self.last_s_mm
        worst = self.waypoint if self.worst_waypoint is None else self.worst_waypoint
        if self.kind is FailureKind.INFEASIBLE:
            return {
                "waypoint": self.waypoint, "s_mm": self.s_mm, "last_waypoint": last, "last_s_mm": last_s,
                "worst_waypoint": worst, "kind": self.kind.value, "value": value, "threshold": threshold,
                "unit": self.quantity.value, "where": self.where,
                "limiting": None if self.limiting is None else self.limiting.value, "count": self.count,
            }
        return {
            "waypoint": self.waypoint, "s_mm": self.s_mm, "kind": self.kind.value, "value": value,
            "threshold": threshold, "unit": self.quantity.value, "where": self.where, "last_waypoint": last,
            "last_s_mm": last_s, "worst_waypoint": worst, "count": self.count,
        }


def merge_failures(raw: list[Failure]) -> list[Failure]:
    """Merge consecutive waypoints that fail the same way (kind and culprit) into one stretch.

    Each stretch keeps its first waypoint (``waypoint``, ``s_mm``), its last (``last_waypoint``,
    ``last_s_mm``), the worst value (at ``worst_waypoint``) and the number of waypoints.
    """
    out: list[Failure] = []
    open_: dict[tuple[str, str], Failure] = {}
    for f in sorted(raw, key=lambda f: (f.waypoint, f.kind.value)):
        key = (f.kind.value, f.where)
        cur = open_.get(key)
        if cur is not None and cur.last_waypoint == f.waypoint - 1:
            cur.last_waypoint = f.waypoint
            cur.last_s_mm = f.s_mm
            if (f.kind in WORSE_IS_LARGER) == (f.value > cur.value):
                cur.value = f.value
                cur.worst_waypoint = f.waypoint
            cur.count += 1
        else:
            cur = Failure(f.kind, f.waypoint, f.s_mm, f.value, f.threshold, f.quantity, f.where,
                          last_waypoint=f.waypoint, last_s_mm=f.s_mm, worst_waypoint=f.waypoint, count=1)
            open_[key] = cur
            out.append(cur)
    return out


def report_failures(failures: list[Failure] | list[dict]) -> list[dict]:
    """``report.json``'s ``failures``: each :class:`Failure` converted; entries that are already
    dicts in report units (the verifier's, ``VerifyResult.failures``: a format of its own with
    ``check`` and ``message``, docs/verify.md) are kept as they are."""
    return [f.to_report() if isinstance(f, Failure) else f for f in failures]
