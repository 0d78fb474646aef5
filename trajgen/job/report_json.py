"""report.json of a job: its head (inputs, model, limits, thresholds), its metrics, its bytes.

The job (:mod:`trajgen.job`) fills the rest as it goes (adaptations, global search, warnings,
outputs, verify); :mod:`trajgen.jobfiles.reader` reads the file back.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from trajgen import __version__
from trajgen.fileio import json_ready, sha256_file

if TYPE_CHECKING:
    from trajgen.inputs.build import Setup
    from trajgen.inputs.request import JobRequest
    from trajgen.solve.integrator import IntegrationResult


def input_hashes(req: JobRequest) -> dict:
    """Name, location (relative to the job folder, so ``trajgen verify`` can reload it) and hash."""
    out = {}
    for key, p in (("cell", req.cell), ("path", req.path)):
        p = Path(p)
        loc = os.path.relpath(p.resolve(), Path(req.out).resolve())
        out[key] = {"file": p.name, "location": loc, "sha256": sha256_file(p) if p.is_file() else None}
    return out


def base_report(req: JobRequest, inputs: dict, status: str, setup: Setup | None = None) -> dict:
    rep: dict = {
        "status": status,
        "tool_version": __version__,
        "inputs": inputs,
    }
    if req.stamp:
        rep["stamp"] = req.stamp
    if setup is not None:
        rep["cell"] = setup.cell.name
        rep["robot"] = setup.robot.urdf.stem
        rep["robot_holds"] = setup.cell.robot_holds
        rep["tool"] = {"name": setup.tool_spec.name, "type": setup.tool_spec.type}
        rep["joints"] = list(setup.robot.joint_names)
        rep["virtual_joints"] = list(setup.tool.joint_names)
        rep["objectives"] = [o.name for o in setup.integrator.objectives]
        rep["strategy"] = setup.integrator.settings.strategy
        # which manipulability metrics.csv holds: |det| of the wrist axes, or √det(J Jᵀ) of the task
        rep["manipulability_form"] = "wrist" if setup.cell.optimize.singularity_wrist_only else "task"
        r = setup.robot
        rep["limits"] = {
            "position_rad": [[float(a), float(b)] for a, b in zip(r.lower, r.upper, strict=True)],
            "velocity_rad_s": [float(v) for v in r.velocity],
            "acceleration_rad_s2": [float(v) for v in r.acceleration],
            "virtual": {
                j: [float(a), float(b)]
                for j, a, b in zip(setup.tool.joint_names, setup.tool.lower, setup.tool.upper, strict=True)
            },
        }
        st = setup.integrator.settings
        rep["thresholds"] = {
            "position_mm": st.tol_position * 1e3,
            "orientation_deg": math.degrees(st.tol_orientation),
            "clearance_min_mm": st.clearance_min * 1e3,
            "manipulability_min": st.manipulability_min,
            "max_joint_step_deg": math.degrees(st.max_joint_step),
        }
        if setup.scene is not None:  # the robot's own link pairs left out (SRDF / always in contact)
            rep["scene"] = {"skipped_pairs": list(getattr(setup.scene, "skipped_pairs", []))}
    return rep


def metrics(setup: Setup, result: IntegrationResult) -> dict:
    recs = result.records
    n = setup.robot.n
    pos = max(r.position_error for r in recs) * 1e3
    ori = max(r.orientation_error for r in recs)
    qr = result.q[:, :n]
    jm = np.minimum(qr - setup.robot.lower, setup.robot.upper - qr).min(axis=1)  # per waypoint
    cl = [r.margins["clearance"] for r in recs if "clearance" in r.margins]
    sg = [r.margins["singularity"].margin for r in recs if "singularity" in r.margins]
    closest = min(cl, key=lambda v: v.margin) if cl else None
    min_cl, pair = (closest.margin, closest.where) if closest is not None else (None, "")
    if closest is not None and not closest.where:
        # no pair came within the influence distance at any waypoint: the margin only says
        # "at least ρ"; measure the true smallest distance (the scene's fast geometry)
        min_cl, pair = _clearance_beyond_influence(setup, qr, min_cl)
    return {
        "waypoints": len(recs),
        "path_length_mm": round(float(setup.s_mm[-1]), 3),
        "max_position_error_mm": round(pos, 6),
        "max_orientation_error_deg": round(math.degrees(ori), 6),
        "min_clearance_mm": round(min_cl * 1e3, 3) if min_cl is not None else None,
        "min_clearance_pair": pair,
        "min_manipulability": round(min(sg), 6) if sg else None,
        "min_joint_margin_deg": round(math.degrees(float(jm.min())), 4),
        "integration_steps": result.steps,
        "relaxed_waypoints": sum(1 for r in recs if r.relaxed),
    }


def _clearance_beyond_influence(setup: Setup, qr: np.ndarray, rho: float, reach: float = 1.0) -> tuple[float, str]:
    """Smallest distance (m) and pair over the waypoint configurations, searched within ``reach`` (m).

    Used when no pair came within the influence distance ρ: if none comes within ``reach`` (or ρ,
    the larger) either, that distance is returned as the (lower-bound) margin with an empty pair.
    """
    best, label = max(reach, rho), ""
    for q in qr:
        for pd in setup.scene.distances(q, within=best):
            if pd.distance < best:
                best, label = pd.distance, pd.label
    return best, label


def dump(report: dict) -> str:
    return json.dumps(json_ready(report, default=_se3), indent=2, sort_keys=False) + "\n"


def _se3(v):
    """report.json's form of a pose (the only non-JSON object a report holds)."""
    if isinstance(v, pin.SE3):
        return {"xyz": v.translation.tolist(), "R": v.rotation.tolist()}
    return v


def summary_line(report: dict) -> str:
    """The one line ``trajgen run`` prints for a job (status, size, duration, figures, programs)."""
    m = report.get("metrics", {})
    parts = [f"status {report['status']}", f"{m.get('waypoints', '?')} waypoints"]
    if "duration_s" in m:
        parts.append(f"program {m['duration_s']:.2f} s")
    if m:
        parts.append(f"max error {m['max_position_error_mm']:.4f} mm / {m['max_orientation_error_deg']:.4f} deg")
        parts.append(f"min joint margin {m['min_joint_margin_deg']:.1f} deg")
        if m.get("min_clearance_mm") is not None:
            parts.append(f"min clearance {m['min_clearance_mm']:.1f} mm")
        if m.get("min_manipulability") is not None:
            parts.append(f"min manipulability {m['min_manipulability']:.4f}")
    if report.get("formats"):
        parts.append("programs " + " ".join(f["format"] for f in report["formats"]))
    if report.get("io_events"):
        parts.append(f"{len(report['io_events'])} I/O events")
    return ", ".join(parts)
