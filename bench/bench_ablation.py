"""Ablation over generated cases (issue: null-space optimisation): what each ingredient buys.

Cases: robots × the sample shoes' roughing paths × disc positions. Two roughing cells, the
PA-10 (cells/pa10_roughing.yaml) and the ABB IRB 1600 (cells/abb_roughing.yaml), each with
each shoe's own mesh as the held workpiece and its grinding machine (disc, housing, hood)
moved by three offsets. Configurations, as in the paper's comparison:

  (a) point tool, plain pseudo-inverse (no virtual mechanism, no secondary objective)
  (b) virtual mechanism, joint limits only
  (c) virtual mechanism, all objectives, most critical first (the paper's practice)
  (d) virtual mechanism, all objectives, weighted sum

For each: success rate, worst margins over the converged cases, failure kinds, and the
integration step rate (steps over integration wall time, all starts and per-waypoint checks
included). Writes bench/results/ablation.json.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from trajgen.job import JobRequest, run_job  # noqa: E402

CELLS = {"pa10": ROOT / "cells" / "pa10_roughing.yaml", "abb_irb1600": ROOT / "cells" / "abb_roughing.yaml"}
SHOES = ["reference_last", "court_last", "boot_last"]
DISC_OFFSETS = [[0, 0, 0], [-30, 60, 20], [30, -60, -20]]  # mm, from each cell's own disc position
# (a)-(d): the paper's local method alone (global_search off, automatic recovery still on);
# (e): the cell's default, the two stages (corridor search when the local starts fail)
CONFIGS = {
    "a_point_pinv": {"tool_type": "point", "objectives": [], "global_search": "off"},
    "b_vm_joint_limits": {"objectives": ["joint_limits"], "global_search": "off"},
    "c_vm_all_most_critical": {"objectives": ["joint_limits", "clearance", "singularity"],
                               "strategy": "most_critical", "global_search": "off"},
    "d_vm_all_weighted": {"objectives": ["joint_limits", "clearance", "singularity"], "strategy": "weighted",
                          "global_search": "off"},
    "e_two_stages": {"objectives": ["joint_limits", "clearance", "singularity"], "strategy": "most_critical",
                     "global_search": "auto"},
}


def make_cell(tmp: Path, robot: str, shoe: str, offset: list[float]) -> tuple[Path, list[float]]:
    """The robot's roughing cell with the shoe's mesh and the grinding machine moved by ``offset`` (mm)."""
    src = CELLS[robot]
    data = yaml.safe_load(src.read_text())
    data["robot"]["urdf"] = str((src.parent / data["robot"]["urdf"]).resolve())
    data["workpiece"]["mesh"] = str(ROOT / "cad_samples" / shoe / "last.stl")
    # the grinding machine (housing and hood) moves with its disc
    disc = data["tools"]["disc"]["pose"]["xyz"] = [
        a + b for a, b in zip(data["tools"]["disc"]["pose"]["xyz"], offset, strict=True)
    ]
    for ob in data["obstacles"]:
        if ob["name"].startswith(("machine_", "wheel_")):
            ob["pose"]["xyz"] = [a + b for a, b in zip(ob["pose"]["xyz"], offset, strict=True)]
    out = tmp / f"{robot}_{shoe}_{'_'.join(str(int(v)) for v in disc)}.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out, disc


def run_case(tmp: Path, cell: Path, path: Path, cfg: dict) -> dict:
    t0 = time.perf_counter()
    try:
        res = run_job(JobRequest(cell, path, tmp / "job", report_html=False, **cfg))
        status, rep = res.status, res.report
        steps, integ = res.steps, res.timings.get("integrate", 0.0)
    except Exception as exc:  # an input error is a case that cannot run at all
        status, rep, steps, integ = "error", {"error": str(exc)}, 0, 0.0
    m = rep.get("metrics", {})
    return {
        "status": status,
        "kinds": sorted({f["kind"] for f in rep.get("failures", [])}),
        "min_joint_margin_deg": m.get("min_joint_margin_deg"),
        "min_clearance_mm": m.get("min_clearance_mm"),
        "min_manipulability": m.get("min_manipulability"),
        "steps": steps,
        "integrate_s": round(integ, 3),
        "wall_s": round(time.perf_counter() - t0, 2),
    }


def summarise(rows: list[dict]) -> tuple[dict, set, set]:
    def case(r):
        return r["robot"], r["shoe"], tuple(r["disc_xyz_mm"])

    cases = {case(r) for r in rows}
    feasible = {c for c in cases if any(r["status"] == "ok" for r in rows if case(r) == c)}
    summary = {}
    for name in CONFIGS:
        rs = [r for r in rows if r["config"] == name]
        ok = [r for r in rs if r["status"] == "ok"]

        def worst(key, rows=ok):
            vals = [r[key] for r in rows if r[key] is not None]
            return min(vals) if vals else None

        summary[name] = {
            "success": f"{len(ok)}/{len(rs)}",
            "success_on_feasible": f"{sum(1 for r in ok if case(r) in feasible)}/{len(feasible)}",
            "success_by_robot": {
                rb: f"{sum(1 for r in ok if r['robot'] == rb)}/{sum(1 for r in rs if r['robot'] == rb)}" for rb in CELLS
            },
            "worst_joint_margin_deg": worst("min_joint_margin_deg"),
            "worst_clearance_mm": worst("min_clearance_mm"),
            "worst_manipulability": worst("min_manipulability"),
            "failure_kinds": dict(Counter(k for r in rs for k in r["kinds"])),
            "steps_per_s": round(sum(r["steps"] for r in rs) / max(sum(r["integrate_s"] for r in rs), 1e-9), 1),
        }
    return summary, cases, feasible


def main() -> None:
    rows = []
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        for robot in CELLS:
            for shoe in SHOES:
                path = ROOT / "cad_samples" / shoe / "roughing.csv"
                for offset in DISC_OFFSETS:
                    cell, disc = make_cell(tmp, robot, shoe, offset)
                    for name, cfg in CONFIGS.items():
                        row = {"robot": robot, "shoe": shoe, "disc_xyz_mm": disc, "config": name}
                        row.update(run_case(tmp, cell, path, cfg))
                        rows.append(row)
                        print(f"{robot:12s} {shoe:15s} {str(disc):18s} {name:24s} {row['status']:14s} "
                              f"{row['kinds']}", flush=True)
    summary, cases, feasible = summarise(rows)
    print(f"\n{len(cases)} cases, {len(feasible)} where some configuration converges")
    print("config                   success  on-feasible  worst joint margin  worst clearance  steps/s")
    for name, sm in summary.items():
        print(f"{name:24s} {sm['success']:8s} {sm['success_on_feasible']:12s} {str(sm['worst_joint_margin_deg']):19s} "
              f"{str(sm['worst_clearance_mm']):16s} {sm['steps_per_s']}")
    out = {"cases": len(cases), "feasible_cases": len(feasible), "summary": summary, "runs": rows}
    dst = ROOT / "bench" / "results" / "ablation.json"
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
