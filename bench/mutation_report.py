"""bench/results/mutation.json from a mutmut 3 run (``make mutation``; docs/verify.md, "Mutation
testing"): the mutants, killed, survived and timeouts, in all and per module, and each survivor's
file, line and change (its diff, as ``mutmut show <name>`` prints it).

Reads what mutmut left in mutants/: ``<file>.meta`` (JSON, ``exit_code_by_key``: the exit code
of the tests with each mutant active) beside each mutated file. Run from the repository root,
after ``mutmut run``::

    .venv/bin/python bench/mutation_report.py [--mutants mutants] [--out bench/results/mutation.json]
"""

from __future__ import annotations

import argparse
import ast
import json
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# mutmut's own reading of the exit codes (mutmut/stats.py status_by_exit_code), used when it is
# not importable: 1 / 3 a failing test, 0 every test passed, the timeouts SIGXCPU (or 36)
_STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", 36: "timeout",
           37: "caught by type check", -24: "timeout", 24: "timeout", 152: "timeout", 255: "timeout",
           -11: "segfault", -9: "segfault", 2: "interrupted", None: "not checked"}


def _status(code) -> str:
    try:
        from mutmut.stats import status_by_exit_code
    except ImportError:
        return _STATUS.get(code, "suspicious")
    return str(status_by_exit_code[code])


def _diff(name: str, path: str) -> str | None:
    try:
        from mutmut.mutation.diff_apply import get_diff_for_mutant
    except ImportError:
        return None
    try:
        return get_diff_for_mutant(name, path=path)
    except Exception:  # a mutant whose function mutmut cannot find again: no diff, still counted
        return None


def _function(name: str) -> str:
    """``trajgen.verify.limits.x__net_ratio__mutmut_3`` → ``_net_ratio`` (a method: its name)."""
    last = name.rsplit(".", 1)[1]
    last = re.sub(r"__mutmut_\d+$", "", last)
    last = last[2:] if last.startswith("x_") else last
    return last.split("ǁ")[-1]


def _line(source: str, function: str, diff: str | None) -> int | None:
    """The file line the mutant changes: the diff's first removed line, located by its hunk
    header (lines counted from the function's first line, as mutmut diffs the function alone)
    and checked against the original file; else the first line of the function equal to it."""
    if not diff:
        return None
    lines = source.splitlines()
    start, end = 1, len(lines)
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and node.name == function:
            start = min([node.lineno] + [d.lineno for d in node.decorator_list])
            end = node.end_lineno or len(lines)
            break
    old = None  # the old-side line number within the function
    first_removed = None
    for ln in diff.splitlines():
        m = re.match(r"@@ -(\d+)", ln)
        if m:
            old = int(m.group(1))
            continue
        if old is None or ln.startswith(("---", "+++")):
            continue
        if ln.startswith("-"):
            first_removed = (old, ln[1:].strip())
            break
        if not ln.startswith("+"):
            old += 1
    if first_removed is None:
        return None
    k = start - 1 + first_removed[0]
    if 1 <= k <= len(lines) and lines[k - 1].strip() == first_removed[1]:
        return k
    for k in range(start, end + 1):
        if lines[k - 1].strip() == first_removed[1]:
            return k
    return None


def _change(diff: str | None) -> str | None:
    """The changed lines only: ``- old`` / ``+ new``."""
    if not diff:
        return None
    keep = [ln for ln in diff.splitlines() if ln[:1] in "+-" and not ln.startswith(("---", "+++"))]
    return "\n".join(keep)


def report(mutants: Path) -> dict:
    modules: dict[str, dict] = {}
    survivors = []
    totals = {"mutants": 0, "killed": 0, "survived": 0, "timeouts": 0, "other": 0}
    for meta in sorted(mutants.rglob("*.py.meta")):
        rel = meta.relative_to(mutants).as_posix()[: -len(".meta")]
        codes = json.loads(meta.read_text()).get("exit_code_by_key", {})
        if not codes:
            continue
        src = ROOT / rel
        source = src.read_text() if src.exists() else ""
        row = {"mutants": 0, "killed": 0, "survived": 0, "timeouts": 0, "other": 0}
        for name, code in sorted(codes.items(), key=lambda kv: (kv[0].rsplit("_", 1)[0], int(kv[0].rsplit("_", 1)[1]))):
            st = _status(code)
            key = {"killed": "killed", "survived": "survived", "timeout": "timeouts"}.get(st, "other")
            row["mutants"] += 1
            row[key] += 1
            if st == "survived":
                diff = _diff(name, rel)
                survivors.append(
                    {
                        "mutant": name,
                        "file": rel,
                        "function": _function(name),
                        "line": _line(source, _function(name), diff) if source else None,
                        "change": _change(diff),
                    }
                )
        modules[rel] = row
        for k, v in row.items():
            totals[k] += v
    stats = mutants / "mutmut-stats.json"
    return {
        "tool": "mutmut",
        "tool_version": _version(),
        "config": "pyproject.toml [tool.mutmut]",
        **totals,
        "score": round(totals["killed"] / totals["mutants"], 4) if totals["mutants"] else None,
        "modules": modules,
        "survivors": survivors,
        "tests_collected": len(json.loads(stats.read_text()).get("duration_by_test", {})) if stats.exists() else None,
    }


def _version() -> str | None:
    try:
        from importlib.metadata import version

        return version("mutmut")
    except Exception:
        return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mutants", type=Path, default=Path("mutants"), help="mutmut's working folder")
    ap.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "mutation.json")
    ap.add_argument("--wall-s", type=float, default=None, help="the run's wall time, recorded as given")
    a = ap.parse_args(argv)
    if not a.mutants.is_dir():
        print(f"no {a.mutants}/: run `mutmut run` (make mutation) first", file=sys.stderr)
        return 2
    doc = report(a.mutants)
    if a.wall_s is not None:
        doc["wall_s"] = a.wall_s
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.write_text(json.dumps(doc, indent=2, ensure_ascii=False) + "\n")
    per = ", ".join(f"{Path(m).name} {r['killed']}/{r['mutants']}" for m, r in doc["modules"].items())
    print(
        f"{doc['mutants']} mutants: {doc['killed']} killed, {doc['survived']} survived, {doc['timeouts']} timeouts "
        f"({per}) → {a.out}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
