"""The fast reach check (trajgen.solve.reach): how soon a job whose tool stands beyond reach fails,
and what the check costs a job that is within reach.

* **beyond reach**: the bundled roughing cell with the robot's base moved 1 m away from the disc
  (x −1000 mm), on the full reference roughing loop (421 waypoints): ``trajgen run`` as a process
  with ``--no-report`` and with the report, and ``run_job`` in this process (no HTML), its wall
  and CPU time; the verdict must come from the reach check (``global_search.stage`` ``reach``).
* **within reach**: the check alone (``trajgen.diagnosis.precheck``: the check, the path's quality
  and the warnings) on every bundled job, seconds each, and on every generated case of the
  robustness suite (``bench/robustness_cases.py``, seed 16, 40 cells nobody tuned, each with its
  first waypoint and those at 1/3 and 2/3 of the path reachable by construction): how many it
  blocks (it must block none) and its median and largest time.

Medians over ``REPEATS``; the machine's CPU count and load average are recorded beside the figures
(bench/results/reach.json).
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "scripts"))

from bundled_jobs import BUNDLED, SAMPLES  # noqa: E402

from trajgen.diagnosis import precheck  # noqa: E402
from trajgen.fileio import atomic_write_text  # noqa: E402
from trajgen.inputs.build import build_setup  # noqa: E402
from trajgen.job import JobRequest, run_job  # noqa: E402

CELLS, REF = ROOT / "cells", ROOT / "cad_samples" / "reference_last"
REPEATS = 3


def _far_cell(folder: Path) -> Path:
    data = yaml.safe_load((CELLS / "pa10_roughing.yaml").read_text())
    data["robot"]["urdf"] = str((CELLS / data["robot"]["urdf"]).resolve())
    data["workpiece"]["mesh"] = str((CELLS / data["workpiece"]["mesh"]).resolve())
    data["robot"]["base"]["xyz"] = [-1000, 0, 0]
    cell = folder / "far.yaml"
    cell.write_text(yaml.safe_dump(data, sort_keys=False))
    return cell


def _trajgen() -> str:
    exe = Path(sys.executable).with_name("trajgen")
    return str(exe) if exe.exists() else "trajgen"


def main() -> None:
    out: dict = {"cpus": os.cpu_count(), "load_before": list(os.getloadavg())}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cell, path = _far_cell(tmp), REF / "roughing.csv"
        proc: dict[str, list[float]] = {"no_report": [], "report": []}
        proc_cpu: dict[str, list[float]] = {"no_report": [], "report": []}
        for _ in range(REPEATS):
            for key, extra in (("no_report", ["--no-report"]), ("report", [])):
                r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
                t0 = time.perf_counter()
                rc = subprocess.run([_trajgen(), "run", str(cell), str(path), "--out", str(tmp / key), *extra],
                                    capture_output=True).returncode
                proc[key].append(time.perf_counter() - t0)
                r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
                proc_cpu[key].append(r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime)
                assert rc == 3, rc
        walls, cpus = [], []
        rep = {}
        for k in range(REPEATS):
            c0, t0 = time.process_time(), time.perf_counter()
            res = run_job(JobRequest(cell, path, tmp / f"inproc{k}", report_html=False))
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
            rep = res.report
        assert rep["global_search"]["stage"] == "reach"
        out["beyond_reach"] = {
            "process_no_report_s": round(statistics.median(proc["no_report"]), 3),
            "process_no_report_cpu_s": round(statistics.median(proc_cpu["no_report"]), 3),
            "process_with_report_s": round(statistics.median(proc["report"]), 3),
            "process_with_report_cpu_s": round(statistics.median(proc_cpu["report"]), 3),
            "in_process_wall_s": round(statistics.median(walls), 3),
            "in_process_cpu_s": round(statistics.median(cpus), 3),
            "deficit_mm": rep["causes"][0]["figures"]["deficit_mm"],
            "direction": rep["causes"][0]["figures"]["direction"],
        }
        within = {}
        for cname, pname, tool in BUNDLED.values():
            sample = SAMPLES / pname
            setup = build_setup(JobRequest(CELLS / cname, sample, tmp / "x", tool=tool))
            ts = []
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                pre = precheck(setup, sample)
                ts.append(time.perf_counter() - t0)
            assert pre.reach.ok, (cname, pname)
            key = f"{Path(cname).stem}/{sample.name}{'/' + tool if tool else ''}"
            within[key] = round(statistics.median(ts), 3)
        out["within_reach_precheck_s"] = within
        sys.path.insert(0, str(ROOT / "bench"))
        import robustness_cases as rc

        cases = rc.generate_cases(tmp / "cases")
        times, blocked = [], []
        for c in cases:
            setup = build_setup(JobRequest(tmp / "cases" / c.cell, tmp / "cases" / c.path, tmp / "x"))
            t0 = time.perf_counter()
            pre = precheck(setup, c.path)
            times.append(time.perf_counter() - t0)
            if pre.blocked:
                blocked.append(c.index)
        out["generated_cases"] = {"seed": rc.SEED, "cases": len(cases), "blocked": blocked,
                                  "median_s": round(statistics.median(times), 3), "max_s": round(max(times), 3)}
    out["load_after"] = list(os.getloadavg())
    (ROOT / "bench" / "results").mkdir(parents=True, exist_ok=True)
    atomic_write_text(ROOT / "bench" / "results" / "reach.json", json.dumps(out, indent=1) + "\n")
    b = out["beyond_reach"]
    print(f"beyond reach: process {b['process_no_report_s']} s wall, {b['process_no_report_cpu_s']} s CPU "
          f"(--no-report), {b['process_with_report_s']} s wall, {b['process_with_report_cpu_s']} s CPU (report); in "
          f"process {b['in_process_wall_s']} s wall, {b['in_process_cpu_s']} s CPU; deficit "
          f"{b['deficit_mm']} mm along {b['direction']}")
    print("within reach, precheck: " + ", ".join(f"{k} {v} s" for k, v in within.items()))
    g = out["generated_cases"]
    print(f"generated cases (seed {g['seed']}): {len(g['blocked'])} of {g['cases']} blocked {g['blocked']}, "
          f"median {g['median_s']} s, max {g['max_s']} s")
    print(f"cpus {out['cpus']}, load {out['load_before']} -> {out['load_after']}")


if __name__ == "__main__":
    main()
