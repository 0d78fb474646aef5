"""04 — reading a job folder's report.json (DESIGN.md §4.3, docs/report.md).

    python examples/04_read_report.py JOB_DIR

report.json is plain JSON, in mm and degrees: the status, the inputs with their hashes, the
metrics (worst margins, durations), the optimiser's settings and, when a job did not converge,
its failures (kind, waypoint stretch, value against threshold, culprit). Example 01 writes a job
folder to read; a not-converged one shows its failures.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

job = Path(sys.argv[1] if len(sys.argv) > 1 else "out/example_01")
report = json.loads((job / "report.json").read_text())

print(f"{job.name}: {report['status']}  (trajgen {report['tool_version']})")
for name, entry in report["inputs"].items():  # every input file, with its sha256
    if isinstance(entry, dict) and "sha256" in entry:
        print(f"  input {name}: {entry['file']} {entry['sha256'][:12]}…")
m = report.get("metrics", {})
for key in ("max_position_error_mm", "max_orientation_error_deg", "min_clearance_mm", "duration_s"):
    if key in m:
        print(f"  {key} = {m[key]}")
for f in report.get("failures", []):  # only when status is not_converged
    stretch = f"waypoints {f['waypoint']}–{f.get('last_waypoint', f['waypoint'])}"
    print(f"  failure: {f['kind']} at {stretch}: {f['value']} {f.get('unit', '')} "
          f"(threshold {f['threshold']}) {f.get('where', '')}")
print("  programs:", ", ".join(p for p in report.get("outputs", []) if p.startswith("program")) or "none")
