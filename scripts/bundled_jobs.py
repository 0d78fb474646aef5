"""Run every bundled job into one folder, and compare two such folders file by file.

    python scripts/bundled_jobs.py run OUT          # OUT/<job>/ for each bundled job, OUT/hashes.json
    python scripts/bundled_jobs.py compare A B      # the same bytes, or the same numbers within tolerance

A refactor must leave every file of every job the same bytes (``compare`` says ``same bytes``);
a faster computation may change the last bits once, and ``compare`` then checks every number of
the CSV tables and report.json within the physical tolerances (contact 0.001 mm, angles 0.001°,
margins 0.01 mm / 0.01°, times 1e-6 s; anything else 1e-9 relative) and lists what differs.
Exit 0 when every file agrees, 1 otherwise.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import math
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CELLS, SAMPLES = ROOT / "cells", ROOT / "cad_samples"

#: The bundled jobs, the one list of them (the reach bench and the diagnosis tests read it too):
#: name → (cell file under cells/, path file under cad_samples/, tool or None for the cell's own).
BUNDLED: dict[str, tuple[str, str, str | None]] = {
    "pa10_roughing": ("pa10_roughing.yaml", "reference_last/roughing.csv", None),
    "abb_roughing": ("abb_roughing.yaml", "reference_last/roughing.csv", None),
    "abb_polishing": ("abb_finishing.yaml", "reference_last/polishing.csv", None),
    "abb_cream": ("abb_finishing.yaml", "reference_last/cream.csv", "brush"),
    "abb_spray": ("abb_finishing.yaml", "reference_last/spray.csv", "spray"),
    "pa10_brush_on_flange": ("pa10_brush_on_flange.yaml", "reference_last/polishing.csv", None),
}

#: name → trajgen run arguments (cell, path, options)
JOBS: dict[str, list[str]] = {
    name: [str(CELLS / cell), str(SAMPLES / path), *(["--tool", tool] if tool else [])]
    for name, (cell, path, tool) in BUNDLED.items()
}

#: report.json / CSV keys → absolute tolerance (units as written: mm, deg, s)
TOLERANCES = {
    "position": 1e-3, "error_mm": 1e-3, "_mm": 1e-2, "orientation": 1e-3, "_deg": 1e-2, "margin": 1e-2,
    "t": 1e-6, "_s": 1e-6, "seconds": None,
}


def _trajgen() -> str:
    exe = Path(sys.executable).with_name("trajgen")
    return str(exe) if exe.exists() else "trajgen"


def run(out: Path) -> int:
    out.mkdir(parents=True, exist_ok=True)
    hashes: dict[str, dict[str, str]] = {}
    for name, args in JOBS.items():
        job = out / name
        res = subprocess.run([_trajgen(), "run", *args, "--out", str(job)], capture_output=True, text=True)
        print(f"{name:24s} exit {res.returncode}  {res.stdout.strip().splitlines()[-1] if res.stdout.strip() else ''}")
        hashes[name] = {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(job.iterdir())
                        if f.is_file()}
    (out / "hashes.json").write_text(json.dumps(hashes, indent=1, sort_keys=True) + "\n")
    return 0


def _tolerance(key: str) -> float | None:
    """The absolute tolerance for a value named ``key`` (None: not compared, e.g. wall times)."""
    k = key.lower()
    if "second" in k or "timing" in k or k in ("elapsed", "wall"):
        return None
    for suffix, tol in TOLERANCES.items():
        if k == suffix or k.endswith(suffix) or suffix in k:
            return tol
    return 0.0


def _close(a: float, b: float, tol: float) -> bool:
    return a == b or (math.isfinite(a) and math.isfinite(b) and abs(a - b) <= tol + 1e-9 * max(abs(a), abs(b)))


def _compare_json(a, b, where: str, out: list[str]) -> None:
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                out.append(f"{where}.{k}: only in {'B' if k not in a else 'A'}")
            else:
                _compare_json(a[k], b[k], f"{where}.{k}", out)
    elif isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            out.append(f"{where}: {len(a)} vs {len(b)} items")
        for i, (x, y) in enumerate(zip(a, b, strict=False)):
            _compare_json(x, y, f"{where}[{i}]", out)
    elif isinstance(a, int | float) and isinstance(b, int | float) and not isinstance(a, bool):
        tol = _tolerance(where.rsplit(".", 1)[-1].split("[")[0])
        if tol is not None and not _close(float(a), float(b), tol):
            out.append(f"{where}: {a} vs {b}")
    elif a != b and not any(k in where for k in ("sha256", "version", "location")):
        out.append(f"{where}: {str(a)[:60]!r} vs {str(b)[:60]!r}")


def _compare_csv(a: str, b: str, name: str, out: list[str]) -> None:
    ra = [r for r in csv.reader(io.StringIO(a)) if r and not r[0].startswith("#")]
    rb = [r for r in csv.reader(io.StringIO(b)) if r and not r[0].startswith("#")]
    if len(ra) != len(rb) or ra[:1] != rb[:1]:
        out.append(f"{name}: {len(ra)} vs {len(rb)} rows, header {ra[:1]} vs {rb[:1]}")
        return
    head = ra[0]
    worst: dict[str, float] = {}
    for x, y in zip(ra[1:], rb[1:], strict=True):
        for col, u, v in zip(head, x, y, strict=False):
            try:
                fu, fv = float(u), float(v)
            except ValueError:
                if u != v:
                    out.append(f"{name}: column {col} {u!r} vs {v!r}")
                continue
            tol = _tolerance(col)
            tol = 1e-6 if tol == 0.0 else tol  # joint columns (rad): 1e-6 rad = 0.00006°
            if tol is not None and not _close(fu, fv, tol):
                worst[col] = max(worst.get(col, 0.0), abs(fu - fv))
    out += [f"{name}: column {c} differs by up to {d:.3g}" for c, d in sorted(worst.items())]


def compare(a: Path, b: Path) -> int:
    bad = 0
    for name in JOBS:
        fa = {f.name for f in (a / name).iterdir() if f.is_file()}
        fb = {f.name for f in (b / name).iterdir() if f.is_file()}
        notes: list[str] = [f"only in {x}: {sorted(s)}" for x, s in (("A", fa - fb), ("B", fb - fa)) if s]
        same = 0
        for f in sorted(fa & fb):
            ba, bb = (a / name / f).read_bytes(), (b / name / f).read_bytes()
            if ba == bb:
                same += 1
            elif f.endswith(".json"):
                _compare_json(json.loads(ba), json.loads(bb), f, notes)
            elif f.endswith(".csv"):
                _compare_csv(ba.decode(), bb.decode(), f, notes)
            else:
                notes.append(f"{f}: bytes differ")
        verdict = "same bytes" if same == len(fa | fb) else ("within tolerance" if not notes else "DIFFERS")
        print(f"{name:24s} {same}/{len(fa | fb)} files identical: {verdict}")
        for n in notes[:20]:
            print(f"    {n}")
        bad += bool(notes)
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "run":
        sys.exit(run(Path(sys.argv[2])))
    if len(sys.argv) == 4 and sys.argv[1] == "compare":
        sys.exit(compare(Path(sys.argv[2]), Path(sys.argv[3])))
    print(__doc__)
    sys.exit(2)
