"""trajgen.failures: failures in SI, merged into stretches, converted to mm/degrees only for report.json."""

from __future__ import annotations

import json
import math

import pytest

from trajgen.failures import Failure, FailureKind, Quantity, merge_failures, report_failures

K, Q = FailureKind, Quantity


def test_report_units_and_rounding():
    """Lengths in mm, angles in degrees, a prismatic joint's margin in m, values rounded after the
    conversion (as report.json always had them)."""
    cases = [
        (Failure(K.COLLISION, 3, 4.5, 0.0012345678, 0.005, Q.LENGTH, "a|b"), 1.234568, 5.0, "mm"),
        (Failure(K.DISCONTINUITY, 3, 4.5, math.radians(7.25), math.radians(5.0), Q.ANGLE, "J4"), 7.25, 5.0, "deg"),
        (Failure(K.JOINT_LIMIT, 3, 4.5, -0.0021, 0.0, Q.JOINT_LENGTH, "s"), -0.0021, 0.0, "m"),
        (Failure(K.SINGULARITY, 3, 4.5, 0.00312, 0.01, Q.NUMBER, "wrist"), 0.00312, 0.01, ""),
    ]
    for f, value, threshold, unit in cases:
        r = f.to_report()
        assert (r["value"], r["threshold"], r["unit"]) == (value, threshold, unit)
        assert r["kind"] == f.kind.value and r["last_waypoint"] == 3 and r["count"] == 1
        assert type(r["kind"]) is str and type(r["value"]) is float  # plain JSON types, no enum in the file
        assert json.loads(json.dumps(r)) == r
    tol = Failure(K.TOLERANCE, 0, 0.0, 1.0000004e-4, 1e-4, Q.LENGTH)
    assert tol.to_report()["value"] == round(1.0000004e-4 * 1e3, 6)


def test_merge_keeps_stretches_and_the_worst_value():
    raw = [Failure(K.COLLISION, i, float(i), d, 0.005, Q.LENGTH, "a|b") for i, d in
           enumerate([0.004, 0.001, 0.003])]
    raw += [Failure(K.UNREACHABLE, i, float(i), e, 1e-4, Q.LENGTH) for i, e in [(0, 0.002), (1, 0.009), (3, 0.5)]]
    merged = merge_failures(raw)
    col = [f for f in merged if f.kind is K.COLLISION]
    assert len(col) == 1 and (col[0].waypoint, col[0].last_waypoint, col[0].count) == (0, 2, 3)
    assert col[0].value == 0.001 and col[0].worst_waypoint == 1  # smaller clearance is worse
    unr = sorted((f for f in merged if f.kind is K.UNREACHABLE), key=lambda f: f.waypoint)
    assert [(f.waypoint, f.last_waypoint) for f in unr] == [(0, 1), (3, 3)]  # a gap splits the stretch
    assert unr[0].value == 0.009 and unr[0].worst_waypoint == 1  # larger error is worse
    assert raw[1].last_waypoint is None  # the raw failures are left as they were


def test_infeasible_entry_and_dict_passthrough():
    f = Failure(K.INFEASIBLE, 10, 15.0, 0.002, 0.005, Q.LENGTH, "link|hood", last_waypoint=20, last_s_mm=30.0,
                worst_waypoint=12, count=11, limiting=K.COLLISION)
    r = f.to_report()
    assert list(r) == ["waypoint", "s_mm", "last_waypoint", "last_s_mm", "worst_waypoint", "kind", "value",
                       "threshold", "unit", "where", "limiting", "count"]
    assert r["limiting"] == "collision" and r["value"] == 2.0 and r["threshold"] == 5.0
    already = {"waypoint": 0, "kind": "unreachable", "value": 3.2, "threshold": 1.0, "unit": "mm", "where": "x"}
    assert report_failures([f, already]) == [r, already]
    # the read-only view of the unit-free fields (report/ code reads failures this way)
    assert f.get("kind") == "infeasible" and f.get("last_waypoint") == 20
    assert Failure(K.COLLISION, 4, 6.0, 0.0, 0.005, Q.LENGTH).get("last_waypoint", 4) == 4
    with pytest.raises(KeyError):
        f.get("value")  # a value has a unit: it is read through to_report()
