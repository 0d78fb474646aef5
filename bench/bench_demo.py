"""The demo job, stage by stage: load, integrate, retime, write; integration steps and steps/s.

Runs the job of `make demo` several times through trajgen.job.run_job and reports medians.
Also runs the integrator alone (all starts, as the job does) with the joint-limit objective
only and with all the cell's objectives, for the raw step rates. A step rate counts every
redundancy-resolution step (sub-steps and closed-loop corrections) over the whole integration
wall time, the per-waypoint convergence checks included.
"""

from __future__ import annotations

import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from trajgen.build import build_setup  # noqa: E402
from trajgen.corridor import search_corridor  # noqa: E402
from trajgen.job import JobRequest, run_job  # noqa: E402

CELL = ROOT / "cells" / "pa10_roughing.yaml"
PATH = ROOT / "cad_samples" / "reference_last" / "roughing.csv"
REPEATS = 3


def main() -> None:
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(REPEATS):
            res = run_job(JobRequest(CELL, PATH, Path(tmp) / f"job{k}"))
            runs.append(res)
    stages = {k: statistics.median(r.timings.get(k, 0.0) for r in runs) for k in runs[0].timings}
    steps = runs[0].steps
    rates = {}
    for label, objectives in (("joint_limits_only", ["joint_limits"]), ("all_objectives", None)):
        setup = build_setup(JobRequest(CELL, PATH, Path("unused"), objectives=objectives))
        per = []
        for _ in range(REPEATS):
            t0 = time.perf_counter()
            r = setup.integrator.run(setup.poses, setup.s_mm, setup.robot.home, setup.qv_seeds, setup.robot_seeds)
            per.append(r.steps / (time.perf_counter() - t0))
        rates[label] = {"steps": r.steps, "converged": r.converged, "steps_per_s": round(statistics.median(per), 1)}
    # the global stage on the demo: the corridor search alone, against the local integration
    setup = build_setup(JobRequest(CELL, PATH, Path("unused")))
    starts = [setup.robot.home, *setup.robot_seeds]
    search, local = [], []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        c = search_corridor(setup.integrator, setup.poses, setup.s_mm, starts)
        search.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        setup.integrator.run(setup.poses, setup.s_mm, setup.robot.home, setup.qv_seeds, setup.robot_seeds)
        local.append(time.perf_counter() - t0)
    glob = {
        "corridor_found": c.found,
        "corridor_seconds": round(statistics.median(search), 4),
        "local_integration_seconds": round(statistics.median(local), 4),
        "ratio_global_to_local": round(statistics.median(search) / statistics.median(local), 2),
        "stats": c.stats,
        "runs_in_auto_mode": "only when the local starts fail (not on the demo)",
    }
    out = {
        "job": "demo (pa10_roughing, reference_last roughing)",
        "status": runs[0].status,
        "waypoints": runs[0].report.get("metrics", {}).get("waypoints"),
        "integration_steps": steps,
        "steps_per_second_job": round(steps / stages["integrate"], 1),
        "integrator_alone": rates,
        "global_stage": glob,
        "stage_seconds_median": {k: round(v, 4) for k, v in stages.items()},
        "repeats": REPEATS,
    }
    print(json.dumps(out, indent=2))
    dst = ROOT / "bench" / "results" / "demo.json"
    dst.parent.mkdir(parents=True, exist_ok=True)
    dst.write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
