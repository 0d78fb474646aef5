"""01 — one job from a cell and a path, with the Python API.

    python examples/01_one_job.py [OUT_DIR]

The same as ``trajgen run CELL PATH --out OUT_DIR``: load and check the inputs, integrate the
path with the null-space optimiser, retime it, write the programs, verify them independently.
A short slice of the bundled roughing path keeps it to a few seconds.
"""

from __future__ import annotations

import sys
from pathlib import Path

from _slice import CELLS, SAMPLES, path_slice

from trajgen.job import JobRequest, run_job

out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/example_01")
path = path_slice(SAMPLES / "roughing.csv", 40, out.parent / "roughing_40.csv")

req = JobRequest(
    cell=CELLS / "pa10_roughing.yaml",  # robot, tools, workpiece, obstacles, optimiser settings
    path=path,  # x,y,z, normal, tangent per waypoint, in the workpiece frame (mm)
    out=out,  # the job folder: written as one unit (a staged folder swapped in at the end)
    formats=["csv", "krl"],  # instead of the cell's output.formats
    report_html=False,  # skip report.html (and its figures) to stay fast
)
res = run_job(req)

# status: ok (exit code 0), not_converged (3: report.json says why), error (2: bad input)
print(f"status: {res.status} (exit code {res.exit_code})")
print(res.message)
m = res.report["metrics"]
print(f"max position error: {m['max_position_error_mm']} mm, min clearance: {m['min_clearance_mm']} mm")
print("files:", ", ".join(sorted(p.name for p in out.iterdir())))
sys.exit(res.exit_code)
