"""``trajgen verify``: an independent check of a written job folder (DESIGN.md §2, §4.3, §5).

Nothing the integrator or the retimer reported is trusted: every figure is recomputed from
the files in the folder and the job's inputs, reloaded through :func:`trajgen.build.build_setup`.

Checks (each yields :class:`VerifyViolation` records and one row of the summary table):

``inputs``
    The SHA-256 of the cell and path files (found by their ``location`` in report.json,
    relative to the job folder), of the robot URDF and of the workpiece mesh still equal the
    hashes in report.json (else ``input_changed``; a missing file is ``input_missing`` and
    the checks that need the model are skipped).
``time_steps``
    Every program.csv row is 1/rate_hz after the previous one:
    |t_k+1 − t_k − 1/rate_hz| ≤ 2 ε_t + 1e-9 s, ε_t the CSV's printed time precision; the
    first row is at t = 0.
``position`` / ``velocity`` / ``acceleration`` / ``jerk``
    :func:`trajgen.retime.limits_check.check_limits` on program.csv's q alone (divided
    differences of the rows, with the CSV's rounding ε_q as allowance, and the retimer's own
    relative allowance over the velocity / acceleration / jerk limits, :data:`RELATIVE_TOLERANCE`:
    1e-4, 1e-3, 1e-3; the summary shows the ratio to the nominal limit). Jerk is checked where
    the cell limits it and only over the ruckig stretches (approach, retract): the TOPP-RA
    process stretch is velocity/acceleration-limited only (DESIGN.md §5, constant
    acceleration segments), so its jerk is not bounded by the contract.
``contact``
    At each waypoint i of waypoints.csv: q_r(t_i) from program.csv by a cubic spline through
    its rows at the waypoint's time t_i, q_v from waypoints.csv, then (trajgen/contact.py)

        workpiece mode:  F = base·flange(q_r)·mount·P_i,   T = tool_pose·V(q_v)·C
        tool mode:       F = wp_pose·P_i,                   T = base·flange(q_r)·mount·V(q_v)·C
        e = log6(F⁻¹T) = (e_p, e_ω) in F's frame

    position error |p_T − p_F| ≤ tolerance.position_mm; orientation error |e_ω| ≤
    tolerance.orientation_deg, or, on rows that metrics.csv marks ``relaxed=1``, the
    rotation about the contact normal |e_ω,z| ≤ tolerance.orientation_deg and the tilt
    |(e_ω,x, e_ω,y)| ≤ the tilt tolerance (the path's per-point ``tilt_tol_deg`` where given,
    else the tool's ``tilt_tolerance_deg``).
``clearance``
    The scene's exact geometry (python-fcl, ``exact=True``): the smallest distance over the
    checked pairs within the influence distance ρ (a pair farther than ρ > clearance_min is
    clear) at every waypoint configuration q_r(t_i) and at every k-th process sample, k chosen
    so the check stays within a time budget (default 2.5 s); ≥ clearance_min_mm, no contact.
``motion_collision``
    Approach and retract samples (every k-th, within a fifth of that budget): no checked pair
    in contact (exact geometry and the closed-mesh containment test). clearance_min is a
    process requirement (DESIGN.md §3) and is not applied to the ruckig moves.
``programs``
    Every controller file in the folder is parsed back (:func:`trajgen.programs.parse_program`)
    and compared with program.csv: a knot at time τ that lies on a program.csv row (within the
    cumulated printed time precision) must equal that row within ε_fmt + ε_csv; a knot between
    rows (a resampled stream) must equal the linear interpolation within ε_fmt + ε_csv +
    3·a_max·Δt²/8 (the interpolation error of a path with |q̈| ≤ a_max, with a factor for the
    writer's Hermite interpolant). The last knot must end at the program's duration. Formats
    without times are compared sample by sample when they have as many samples, else as an
    ordered subsequence of the rows.

``program_end``
    program.csv is whole: its ``phase`` column runs approach, process, retract, each once and
    in that order (else ``phase``); waypoint 0 of waypoints.csv is met at the first process
    row (|t_0 − t_first| ≤ 2 ε_t + 5e-7 s) and the last waypoint within the last process row's
    step (t_last − 1/rate < t_n ≤ t_last, same allowance: the process's last row is the first
    sample at or after it), else ``phase``; the program ends at rest (|q_N − q_N−1| ≤ a_max Δt²
    + 2 ε_q per joint) at the retract's end pose, the robot's home (|q_N − home| ≤ 2 ε_q +
    1e-9 rad), with as many rows and the duration report.json states (else ``program_end``).

All angles inside are in rad, lengths in m, times in s; the summary table shows mm and deg.
"""

from __future__ import annotations

import csv
import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from .errors import InputError
from .fileio import sha256_file
from .programs import WRITERS, parse_program, program_format
from .programs.csv_program import read_table
from .retime.limits_check import check_limits

#: Relative allowance over the cell's velocity / acceleration / jerk limits: the retimer's own
#: post-sampling check tolerates 1e-4·v_max and 1e-3·a_max (trajgen/retime/toppra_stretch.py),
#: so a finite difference fails only beyond limit·(1 + rel) (+ the rounding allowance).
RELATIVE_TOLERANCE = {"velocity": 1e-4, "acceleration": 1e-3, "jerk": 1e-3}

#: Files of a job folder that are not controller programs.
_TABLES = {"program.csv", "waypoints.csv", "metrics.csv", "report.json"}
_PART = re.compile(r"^(?P<base>.+)_p\d+\.(mod|src|dat)$", re.IGNORECASE)


@dataclass(frozen=True)
class VerifyViolation:
    """One finding of :func:`verify_job`.

    ``kind`` names the check (``input_changed``, ``input_missing``, ``input_invalid``,
    ``time_step``, ``position``, ``velocity``, ``acceleration``, ``jerk``,
    ``contact_position``, ``contact_orientation``, ``contact_tilt``, ``clearance``,
    ``collision``, ``program_mismatch``, ``program_time``, ``program_unreadable``,
    ``output_missing``, ``joint_names``, ``phase``, ``program_end``). ``file`` is the file concerned (a name in the job
    folder, or an input's path); ``line`` its 1-based line, ``sample`` the program.csv row
    index (0-based, data rows only), ``waypoint`` the path waypoint index, ``knot`` the index
    of a controller file's knot; ``where`` a joint or a link pair. ``value`` and ``limit``
    are in ``unit``.
    """

    kind: str
    message: str
    file: str | None = None
    line: int | None = None
    sample: int | None = None
    waypoint: int | None = None
    knot: int | None = None
    where: str | None = None
    value: float | None = None
    limit: float | None = None
    unit: str = ""

    def location(self) -> str:
        """Where, in words: ``program.csv line 12 (sample 10)``, ``waypoint 3``, …"""
        parts = []
        if self.file:
            parts.append(self.file)
        if self.line is not None:
            parts.append(f"line {self.line}")
        if self.sample is not None:
            parts.append(f"sample {self.sample}")
        if self.knot is not None:
            parts.append(f"knot {self.knot}")
        if self.waypoint is not None:
            parts.append(f"waypoint {self.waypoint}")
        return " ".join(parts)

    def __str__(self) -> str:
        loc = self.location()
        return f"{self.kind}: {loc + ': ' if loc else ''}{self.message}"

    def as_dict(self) -> dict:
        return {k: _plain(v) for k, v in self.__dict__.items() if v is not None and v != ""}


@dataclass
class CheckSummary:
    """One row of the summary table: how many items were checked, how many failed, and the
    worst value found against its limit (``worst``/``limit`` in ``unit``; ``None`` when not
    applicable). ``note`` says what was skipped or how it was sampled."""

    checked: int = 0
    violations: int = 0
    worst: float | None = None
    limit: float | None = None
    unit: str = ""
    note: str = ""


@dataclass
class VerifyResult:
    """Everything :func:`verify_job` found: the violations and the summary table (check name →
    :class:`CheckSummary`, in check order)."""

    job_dir: Path
    violations: list[VerifyViolation] = field(default_factory=list)
    summary: dict[str, CheckSummary] = field(default_factory=dict)
    seconds: float = 0.0
    waypoint_times: np.ndarray | None = None  # s, from waypoints.csv
    sample_times: np.ndarray | None = None  # s, program.csv's t column
    s_mm: np.ndarray | None = None  # arc length of each waypoint (mm), from the reloaded path

    @property
    def ok(self) -> bool:
        return not self.violations

    def failures(self) -> list[dict]:
        """The violations as report.json ``failures`` entries (DESIGN.md §4.3): ``waypoint``
        (the violation's own, else the waypoint nearest in time to its program.csv row, else
        None), ``kind`` mapped to the contract's kinds (limits → ``joint_limit``, contact →
        ``tolerance``, clearance / collision → ``collision``, everything else → ``verify``),
        ``check`` (the verify kind), ``value``, ``threshold``, ``unit``, ``where`` (joint, link
        pair or file) and ``message``."""
        kinds = {
            "position": "joint_limit",
            "velocity": "joint_limit",
            "acceleration": "joint_limit",
            "jerk": "joint_limit",
            "contact_position": "tolerance",
            "contact_orientation": "tolerance",
            "contact_tilt": "tolerance",
            "clearance": "collision",
            "collision": "collision",
        }
        out = []
        for v in self.violations:
            wp = v.waypoint
            if (
                wp is None
                and v.sample is not None
                and self.waypoint_times is not None
                and self.sample_times is not None
                and len(self.waypoint_times)
                and v.sample < len(self.sample_times)
            ):
                wp = int(np.argmin(np.abs(self.waypoint_times - self.sample_times[v.sample])))
            entry = {"waypoint": wp}
            if wp is not None and self.s_mm is not None and wp < len(self.s_mm):
                entry["s_mm"] = round(float(self.s_mm[wp]), 3)
            out.append(
                entry
                | {
                    "kind": kinds.get(v.kind, "verify"),
                    "check": v.kind,
                    "value": _plain(v.value),
                    "threshold": _plain(v.limit),
                    "unit": v.unit,
                    "where": v.where or v.file or "",
                    "message": str(v),
                }
            )
        return out

    def by_kind(self, kind: str) -> list[VerifyViolation]:
        return [v for v in self.violations if v.kind == kind]

    def table(self) -> list[list[str]]:
        """The summary as text rows: check, checked, violations, worst, limit, note."""
        rows = [["check", "checked", "violations", "worst", "limit", "note"]]
        for name, s in self.summary.items():
            rows.append(
                [
                    name,
                    str(s.checked),
                    str(s.violations),
                    "" if s.worst is None else f"{s.worst:.6g} {s.unit}".strip(),
                    "" if s.limit is None else f"{s.limit:.6g} {s.unit}".strip(),
                    s.note,
                ]
            )
        return rows

    def as_dict(self) -> dict:
        return {
            "job": str(self.job_dir),
            "ok": self.ok,
            "seconds": round(self.seconds, 3),
            "summary": {
                k: {kk: _plain(vv) for kk, vv in v.__dict__.items()} for k, v in self.summary.items()
            },
            "violations": [v.as_dict() for v in self.violations],
        }


def _plain(v):
    """JSON-ready scalars (numpy numbers to Python's; non-finite floats to None)."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# ---------------------------------------------------------------------------------------


@dataclass
class _Program:
    """program.csv as read: rows, file lines, times, joints, phases."""

    t: np.ndarray
    q: np.ndarray
    names: list[str]
    phase: np.ndarray
    lines: list[int]
    rate_hz: float | None


def verify_job(job_dir: Path, clearance_budget_s: float = 2.5) -> VerifyResult:
    """Check a written job folder independently (see the module docstring for the checks).

    Raises :class:`InputError` when ``job_dir`` is not the folder of an ``ok`` job (no or
    unreadable report.json, status not ``ok``, program.csv / waypoints.csv / metrics.csv
    missing or malformed). ``clearance_budget_s`` bounds the time of the clearance check (s).
    """
    t_start = time.perf_counter()
    job_dir = Path(job_dir)
    res = VerifyResult(job_dir)
    report = _read_report(job_dir)
    prog = _read_program(job_dir / "program.csv")
    wp = _read_waypoints(job_dir / "waypoints.csv")
    relaxed = _read_relaxed(job_dir / "metrics.csv", len(wp[0]))
    res.waypoint_times, res.sample_times = wp[0], prog.t

    inputs_ok, paths = _check_inputs(job_dir, report, res)
    setup = None
    if inputs_ok is not None:
        setup = _build(report, paths, job_dir, res, changed=not inputs_ok)
    if setup is not None:
        res.s_mm = np.asarray(setup.s_mm, dtype=float)
        _check_hashes_after_build(setup, report, res)
        _check_joint_names(setup, report, prog, wp, res)
        rate = setup.cell.output.rate_hz
        if prog.rate_hz is not None and abs(prog.rate_hz - rate) > 1e-9:
            res.violations.append(
                VerifyViolation(
                    "time_step",
                    f"program.csv says rate_hz {prog.rate_hz:g}, the cell says {rate:g}",
                    "program.csv",
                    value=prog.rate_hz,
                    limit=rate,
                    unit="Hz",
                )
            )
        _check_time_steps(prog, res, rate)
        _check_limits(setup, prog, res)
        qr_wp = _check_contact(setup, prog, wp, relaxed, res)
        _check_clearance(setup, prog, qr_wp, res, clearance_budget_s)
    else:
        _check_time_steps(prog, res, prog.rate_hz)
        for name in ("limits", "contact", "clearance"):
            res.summary[name] = CheckSummary(note="skipped: the job's inputs could not be loaded")
    amax = setup.robot.acceleration if setup is not None else None
    _check_program_end(setup, report, prog, wp, res)
    _check_programs(job_dir, report, prog, amax, res)
    res.seconds = time.perf_counter() - t_start
    return res


# -- reading the folder ------------------------------------------------------------------


def _read_report(job_dir: Path) -> dict:
    file = job_dir / "report.json"
    if not job_dir.is_dir():
        raise InputError("expected a job folder (written by 'trajgen run')", job_dir)
    if not file.is_file():
        raise InputError("not a job folder: report.json is missing", file)
    try:
        rep = json.loads(file.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"expected a JSON report of trajgen run: {exc}", file) from None
    if not isinstance(rep, dict):
        raise InputError("expected a JSON object", file)
    for key in ("status", "inputs", "joints", "virtual_joints", "tool"):
        if key not in rep:
            raise InputError("missing key of a job report", file, key=key)
    if rep["status"] != "ok":
        raise InputError(
            f"status is {rep['status']!r}: only an 'ok' job has a program to verify", file, key="status"
        )
    for key in ("cell", "path"):
        item = rep["inputs"].get(key)
        if not isinstance(item, dict) or "location" not in item or "sha256" not in item:
            raise InputError("expected {file, location, sha256}", file, key=f"inputs.{key}")
    return rep


def _read_program(file: Path) -> _Program:
    if not file.is_file():
        raise InputError("not a complete job folder: program.csv is missing", file)
    header, rows, lines = read_table(file)
    names = [h for h in header[1:] if h != "phase"]
    if not names:
        raise InputError("expected joint columns after 't'", file, line=lines[0] - 1 if lines else 1)
    if not rows:
        raise InputError("expected at least one program row", file)
    jcols = [i for i, h in enumerate(header) if i > 0 and h != "phase"]
    pcol = header.index("phase") if "phase" in header else None
    t = np.empty(len(rows))
    q = np.empty((len(rows), len(jcols)))
    for k, (r, ln) in enumerate(zip(rows, lines, strict=True)):
        try:
            t[k] = float(r[0])
            q[k] = [float(r[i]) for i in jcols]
        except ValueError:
            raise InputError(
                f"expected numbers in the t and joint columns, got {','.join(r)}", file, line=ln
            ) from None
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(q))):
        bad = int(np.nonzero(~(np.isfinite(t) & np.all(np.isfinite(q), axis=1)))[0][0])
        raise InputError("expected finite numbers", file, line=lines[bad])
    phase = np.array([r[pcol] for r in rows]) if pcol is not None else np.full(len(rows), "process")
    rate = None
    with open(file, encoding="utf-8") as fh:
        for raw in fh:
            if not raw.startswith("#"):
                break
            m = re.match(r"#\s*rate_hz:\s*([0-9.eE+-]+)", raw)
            if m:
                rate = float(m.group(1))
    return _Program(t, q, names, phase, lines, rate)


def _read_waypoints(file: Path) -> tuple[np.ndarray, np.ndarray, list[str], list[int]]:
    """(t (s), q (rad / m), column names after t, file lines) of waypoints.csv."""
    if not file.is_file():
        raise InputError("not a complete job folder: waypoints.csv is missing", file)
    text = file.read_text(encoding="utf-8").splitlines()
    reader = csv.reader(text)
    header = next(reader, None)
    if not header or header[:2] != ["index", "t"]:
        raise InputError("expected the header 'index,t,<joints>'", file, line=1)
    ts, qs, lines = [], [], []
    for no, row in enumerate(reader, start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise InputError(f"expected {len(header)} columns, got {len(row)}", file, line=no)
        try:
            ts.append(float(row[1]))
            qs.append([float(x) for x in row[2:]])
        except ValueError:
            raise InputError("expected numbers", file, line=no) from None
        lines.append(no)
    if not ts:
        raise InputError("expected at least one waypoint row", file)
    return np.array(ts), np.array(qs, dtype=float), header[2:], lines


def _read_relaxed(file: Path, count: int) -> np.ndarray:
    """metrics.csv's ``relaxed`` column as booleans, one per waypoint."""
    if not file.is_file():
        raise InputError("not a complete job folder: metrics.csv is missing", file)
    rows = list(csv.DictReader(file.read_text(encoding="utf-8").splitlines()))
    if rows and "relaxed" not in rows[0]:
        raise InputError("expected a 'relaxed' column", file, line=1)
    if len(rows) != count:
        raise InputError(f"expected {count} rows (one per waypoint of waypoints.csv), got {len(rows)}", file)
    return np.array([r["relaxed"].strip() == "1" for r in rows])


# -- inputs -------------------------------------------------------------------------------


def _check_inputs(job_dir: Path, report: dict, res: VerifyResult) -> tuple[bool | None, dict[str, Path]]:
    """Hashes of the cell and path files. Returns (all unchanged, or None if one is missing;
    their paths)."""
    summ = CheckSummary()
    res.summary["inputs"] = summ
    paths: dict[str, Path] = {}
    unchanged: bool | None = True
    for key in ("cell", "path"):
        item = report["inputs"][key]
        p = (job_dir / item["location"]).resolve()
        paths[key] = p
        summ.checked += 1
        if not p.is_file():
            res.violations.append(
                VerifyViolation(
                    "input_missing",
                    f"the job's {key} file is gone (report.json inputs.{key}.location)",
                    str(p),
                    where=key,
                )
            )
            unchanged = None
            continue
        sha = sha256_file(p)
        if sha != item["sha256"]:
            res.violations.append(_input_changed(key, p, sha, item["sha256"]))
            if unchanged is not None:
                unchanged = False
    summ.violations = sum(1 for v in res.violations if v.kind.startswith("input"))
    return unchanged, paths


def _input_changed(key: str, file: Path, sha: str, expected) -> VerifyViolation:
    """An input whose content hash no longer matches the one recorded in report.json."""
    return VerifyViolation(
        "input_changed",
        f"input changed: the {key} file's sha256 is {sha[:12]}…, the job was made from {str(expected)[:12]}…",
        str(file),
        where=key,
    )


def _build(report: dict, paths: dict[str, Path], job_dir: Path, res: VerifyResult, changed: bool):
    from .build import build_setup
    from .job import JobRequest

    tool = report["tool"]
    name = tool.get("name") if isinstance(tool, dict) else tool
    ttype = tool.get("type") if isinstance(tool, dict) else None
    req = JobRequest(paths["cell"], paths["path"], job_dir, tool=name)
    try:
        from .cell import load_cell

        spec_type = load_cell(paths["cell"]).tools[name].type if name else None
        if ttype and spec_type and ttype != spec_type:
            req.tool_type = ttype  # a baseline run (e.g. the point tool)
        return build_setup(req)
    except (InputError, KeyError) as exc:
        if not changed:
            raise
        res.violations.append(
            VerifyViolation(
                "input_invalid",
                f"the changed inputs no longer load: {exc}",
                str(paths["cell"]),
            )
        )
        return None


def _check_hashes_after_build(setup, report: dict, res: VerifyResult) -> None:
    summ = res.summary["inputs"]
    files = {"urdf": setup.robot.urdf}
    if setup.cell.workpiece.mesh is not None:
        files["workpiece_mesh"] = setup.cell.workpiece.mesh.file
    if setup.cell.robot.srdf is not None:
        files["srdf"] = setup.cell.robot.srdf
    for key, p in files.items():
        item = report["inputs"].get(key)
        if not isinstance(item, dict) or "sha256" not in item:
            continue
        summ.checked += 1
        sha = sha256_file(Path(p))
        if sha != item["sha256"]:
            summ.violations += 1
            res.violations.append(_input_changed(key, p, sha, item["sha256"]))


def _check_joint_names(setup, report: dict, prog: _Program, wp, res: VerifyResult) -> None:
    robot = list(setup.robot.joint_names)
    virt = list(setup.tool.joint_names)
    for what, got, want in (
        ("program.csv", prog.names, robot),
        ("waypoints.csv", wp[2], robot + virt),
        ("report.json", list(report["joints"]) + list(report["virtual_joints"]), robot + virt),
    ):
        if got != want:
            res.violations.append(
                VerifyViolation(
                    "joint_names",
                    f"columns {got} differ from the cell's joints {want}",
                    what,
                )
            )


# -- program.csv --------------------------------------------------------------------------


def _check_time_steps(prog: _Program, res: VerifyResult, rate: float | None) -> None:
    """Uniform steps of 1/rate (rate_hz of the cell; of program.csv's header when the cell
    could not be loaded)."""
    if rate is None:
        res.summary["time_steps"] = CheckSummary(note="skipped: no rate_hz known")
        return
    eps_t = WRITERS["csv"].time_precision_s
    dt = 1.0 / rate
    tol = 2 * eps_t + 1e-9
    d = np.diff(prog.t)
    err = np.abs(d - dt)
    bad = np.nonzero(err > tol)[0]
    for k in bad.tolist():
        gap = d[k]
        missing = int(round(gap / dt)) - 1
        extra = f" ({missing} row{'s' if missing > 1 else ''} missing before it)" if gap > 1.5 * dt else ""
        res.violations.append(
            VerifyViolation(
                "time_step",
                f"t = {prog.t[k + 1]:.6f} s is {gap * 1e3:.4f} ms after the previous row, expected "
                f"{dt * 1e3:.4f} ms{extra}",
                "program.csv",
                line=prog.lines[k + 1],
                sample=k + 1,
                value=float(gap),
                limit=dt,
                unit="s",
            )
        )
    if abs(prog.t[0]) > tol:
        res.violations.append(
            VerifyViolation(
                "time_step",
                f"the first row is at t = {prog.t[0]:.6f} s, expected 0",
                "program.csv",
                line=prog.lines[0],
                sample=0,
                value=float(prog.t[0]),
                limit=0.0,
                unit="s",
            )
        )
    res.summary["time_steps"] = CheckSummary(
        len(d),
        int(len(bad) + (abs(prog.t[0]) > tol)),
        float(err.max()) * 1e3 if len(d) else 0.0,
        tol * 1e3,
        "ms",
        f"|Δt − 1/{rate:g} Hz|",
    )


def _check_limits(setup, prog: _Program, res: VerifyResult) -> None:
    r = setup.robot
    eps_q = WRITERS["csv"].joint_precision_rad
    t, q = prog.t, prog.q
    if q.shape[1] != r.n or len(t) < 1:
        return
    if len(t) > 1 and not np.all(np.diff(t) > 0):
        # check_limits needs increasing times; the time_step check has named the rows
        res.summary["limits"] = CheckSummary(note="skipped: program.csv times do not increase")
        return
    names = list(r.joint_names)
    rel = RELATIVE_TOLERANCE
    vlim = r.velocity * (1 + rel["velocity"])
    alim = r.acceleration * (1 + rel["acceleration"])
    found = check_limits(
        t,
        q,
        None,
        None,
        r.lower,
        r.upper,
        vlim,
        alim,
        None,
        joint_names=names,
        q_resolution=eps_q,
    )
    widths = {"position": 0, "velocity": 1, "acceleration": 2, "jerk": 3}
    jerk_note = "jerk not limited by the cell"
    jerk_ratio = None
    if r.jerk is not None:
        from .retime.limits_check import divided_difference

        jerk_ratio = 0.0
        # jerk over the ruckig stretches only (approach / retract): TOPP-RA's process stretch
        # has piecewise-constant acceleration and no jerk bound (DESIGN.md §5)
        jerk_note = "jerk over approach/retract (ruckig) only"
        for a, b in _runs(prog.phase, ("approach", "retract")):
            if b - a < 4:
                continue
            part = check_limits(
                t[a:b],
                q[a:b],
                None,
                None,
                r.lower,
                r.upper,
                vlim,
                alim,
                r.jerk * (1 + rel["jerk"]),
                joint_names=names,
                q_resolution=eps_q,
            )
            d3, w3 = divided_difference(t[a:b], q[a:b], 3)
            if d3.size:
                jerk_ratio = max(jerk_ratio, _net_ratio(d3, w3, eps_q, r.jerk))
            for v in part:
                if v.quantity == "jerk":
                    found.append(
                        type(v)(
                            v.index + a, v.time, v.joint, v.joint_name, v.quantity, v.source, v.value, v.limit
                        )
                    )
    for v in found:
        w = widths[v.quantity]
        rows = f"rows {v.index}–{v.index + w}" if w else f"row {v.index}"
        unit = {"position": "rad", "velocity": "rad/s", "acceleration": "rad/s²", "jerk": "rad/s³"}[
            v.quantity
        ]
        what = "value" if w == 0 else f"finite difference over {rows}"
        res.violations.append(
            VerifyViolation(
                v.quantity,
                f"{v.joint_name} {v.quantity} {what} {v.value:.6g} {unit} beyond {v.limit:.6g} {unit} "
                f"(t = {v.time:.6f} s)",
                "program.csv",
                line=prog.lines[v.index],
                sample=v.index,
                where=v.joint_name,
                value=v.value,
                limit=v.limit,
                unit=unit,
            )
        )
    # summary: the worst use of each limit
    margin = np.minimum(q - r.lower, r.upper - q)
    res.summary["position"] = CheckSummary(
        q.size,
        sum(1 for v in found if v.quantity == "position"),
        math.degrees(float(margin.min())),
        0.0,
        "deg",
        "smallest joint margin",
    )
    for order, name, lim in ((1, "velocity", r.velocity), (2, "acceleration", r.acceleration)):
        ratio = 0.0
        if len(t) > order:
            from .retime.limits_check import divided_difference

            dq, w = divided_difference(t, q, order)
            ratio = _net_ratio(dq, w, eps_q, lim)
        res.summary[name] = CheckSummary(
            max(0, len(t) - order) * r.n,
            sum(1 for v in found if v.quantity == name),
            ratio,
            1.0 + rel[name],
            "",
            f"max (|finite difference| − rounding allowance) / limit, ε_q = {eps_q:g} rad",
        )
    res.summary["jerk"] = CheckSummary(
        sum(max(0, b - a - 3) for a, b in _runs(prog.phase, ("approach", "retract"))) * r.n
        if r.jerk is not None
        else 0,
        sum(1 for v in found if v.quantity == "jerk"),
        jerk_ratio,
        None if jerk_ratio is None else 1.0 + rel["jerk"],
        "",
        jerk_note,
    )


def _net_ratio(d: np.ndarray, w: np.ndarray, eps_q: float, lim: np.ndarray) -> float:
    """max over rows and joints of (|d| − (1e-6 + ε_q·Σ|w|)) / limit, at least 0: how much of the
    limit a finite difference uses beyond what the CSV's rounding can explain (check_limits'
    default tol 1e-6 included)."""
    if d.size == 0:
        return 0.0
    net = np.abs(d) - (1e-6 + eps_q * w)[:, None]
    return max(0.0, float(np.max(net / lim[None, :])))


def _runs(phase: np.ndarray, names: tuple[str, ...]) -> list[tuple[int, int]]:
    """[a, b) index ranges of consecutive rows whose phase is one of ``names`` (each phase its
    own run)."""
    out = []
    a = None
    for k in range(len(phase) + 1):
        cur = phase[k] if k < len(phase) else None
        if a is not None and (cur != phase[a]):
            out.append((a, k))
            a = None
        if a is None and cur is not None and cur in names:
            a = k
    return out


# -- contact ------------------------------------------------------------------------------


def _program_interpolant(prog: _Program):
    """q_r(t) through program.csv's rows: a cubic spline (clamped to the end rows)."""
    if len(prog.t) < 2 or not np.all(np.diff(prog.t) > 0):
        return lambda tt: prog.q[np.clip(np.searchsorted(prog.t, tt), 0, len(prog.t) - 1)]
    spl = CubicSpline(prog.t, prog.q, axis=0)
    t0, t1 = float(prog.t[0]), float(prog.t[-1])
    return lambda tt: spl(np.clip(tt, t0, t1))


def contact_errors(setup, q_r: np.ndarray, q_v: np.ndarray, P: pin.SE3) -> tuple[float, float, float, float]:
    """(position error (m), orientation error (rad), rotation about the normal (rad), tilt (rad))
    of the contact at robot joints ``q_r`` and virtual joints ``q_v`` for the waypoint pose P.

    F and T as in trajgen/contact.py (module docstring here), e = log6(F⁻¹T) in F's frame;
    position |p_T − p_F|, orientation |e_ω|, about the normal |e_ω,z| (F's z is −n), tilt
    |(e_ω,x, e_ω,y)|.
    """
    task = setup.task
    robot = setup.robot
    V = setup.tool.surface_frame(np.asarray(q_v, dtype=float)) * task.C
    if task.robot_holds == "workpiece":
        F = robot.flange_pose(q_r) * task.holder_mount * P
        T = task.fixed_pose * V
    else:
        T = robot.flange_pose(q_r) * task.holder_mount * V
        F = task.fixed_pose * P
    e = pin.log6(F.actInv(T)).vector
    pos = float(np.linalg.norm(T.translation - F.translation))
    w = e[3:]
    return pos, float(np.linalg.norm(w)), abs(float(w[2])), float(np.hypot(w[0], w[1]))


def _check_contact(setup, prog: _Program, wp, relaxed: np.ndarray, res: VerifyResult) -> np.ndarray | None:
    """Contact at every waypoint; returns the robot joints q_r(t_i) used (m × n)."""
    t_wp, q_wp, _, lines = wp
    n, nv = setup.robot.n, setup.tool.n
    opt = setup.cell.optimize
    summ = CheckSummary(unit="mm")
    res.summary["contact_position"] = summ
    summ_o = CheckSummary(unit="deg")
    res.summary["contact_orientation"] = summ_o
    if len(setup.poses) != len(t_wp):
        res.violations.append(
            VerifyViolation(
                "contact_position",
                f"waypoints.csv has {len(t_wp)} waypoints, the path has {len(setup.poses)}",
                "waypoints.csv",
            )
        )
        summ.violations += 1
        return None
    if q_wp.shape[1] != n + nv or prog.q.shape[1] != n:
        return None
    interp = _program_interpolant(prog)
    qr_all = np.atleast_2d(interp(t_wp))
    tilt_tol = np.full(len(t_wp), setup.tool_spec.tilt_tolerance)
    if setup.path.tilt_tol_deg is not None:
        tilt_tol = np.radians(np.asarray(setup.path.tilt_tol_deg, dtype=float))
    worst_p = worst_o = 0.0
    worst_tilt = None
    for i in range(len(t_wp)):
        pos, ang, about_n, tilt = contact_errors(setup, qr_all[i], q_wp[i, n:], setup.poses[i])
        worst_p = max(worst_p, pos)
        where = dict(file="waypoints.csv", line=lines[i], waypoint=i)
        if pos > opt.tol_position:
            res.violations.append(
                VerifyViolation(
                    "contact_position",
                    f"position error {pos * 1e3:.4f} mm > {opt.tol_position * 1e3:g} mm "
                    f"(robot joints from program.csv at t = {t_wp[i]:.6f} s)",
                    value=pos * 1e3,
                    limit=opt.tol_position * 1e3,
                    unit="mm",
                    **where,
                )
            )
            summ.violations += 1
        rel = bool(relaxed[i]) if i < len(relaxed) else False
        o = about_n if rel else ang
        worst_o = max(worst_o, o)
        if o > opt.tol_orientation:
            what = "rotation about the normal" if rel else "orientation error"
            res.violations.append(
                VerifyViolation(
                    "contact_orientation",
                    f"{what} {math.degrees(o):.4f} deg > {math.degrees(opt.tol_orientation):g} "
                    f"deg (t = {t_wp[i]:.6f} s)",
                    value=math.degrees(o),
                    limit=math.degrees(opt.tol_orientation),
                    unit="deg",
                    **where,
                )
            )
            summ_o.violations += 1
        if rel:
            worst_tilt = max(worst_tilt or 0.0, tilt)
            if tilt > tilt_tol[i] + 1e-9:
                res.violations.append(
                    VerifyViolation(
                        "contact_tilt",
                        f"relaxed tilt {math.degrees(tilt):.4f} deg > its tolerance "
                        f"{math.degrees(tilt_tol[i]):g} deg",
                        value=math.degrees(tilt),
                        limit=math.degrees(tilt_tol[i]),
                        unit="deg",
                        **where,
                    )
                )
    summ.checked, summ.worst, summ.limit = len(t_wp), worst_p * 1e3, opt.tol_position * 1e3
    summ.note = "q_r from program.csv (cubic spline) at the waypoint times"
    summ_o.checked, summ_o.worst, summ_o.limit = (
        len(t_wp),
        math.degrees(worst_o),
        math.degrees(opt.tol_orientation),
    )
    nrel = int(np.sum(relaxed))
    summ_o.note = f"{nrel} relaxed rows: about the normal only" if nrel else "full orientation"
    if nrel:
        res.summary["contact_tilt"] = CheckSummary(
            nrel,
            len(res.by_kind("contact_tilt")),
            math.degrees(worst_tilt or 0.0),
            math.degrees(float(np.min(tilt_tol[relaxed]))),
            "deg",
            "relaxed rows (metrics.csv)",
        )
    return qr_all


# -- clearance ----------------------------------------------------------------------------


def _check_clearance(
    setup, prog: _Program, qr_wp: np.ndarray | None, res: VerifyResult, budget_s: float
) -> None:
    scene = setup.scene
    if scene is None:
        res.summary["clearance"] = CheckSummary(note="no collision scene in the cell")
        return
    opt = setup.cell.optimize
    dmin, rho = opt.clearance_min, opt.clearance_influence
    summ = CheckSummary(unit="mm", limit=dmin * 1e3)
    res.summary["clearance"] = summ
    t0 = time.perf_counter()
    worst = math.inf

    def one(q: np.ndarray, **where) -> None:
        nonlocal worst
        pairs = scene.distances(q, within=rho, exact=True)
        summ.checked += 1
        if not pairs:
            worst = min(worst, rho)
            return
        pd = min(pairs, key=lambda p: p.distance)
        worst = min(worst, pd.distance)
        if pd.collision or pd.distance < dmin:
            kind = "collision" if pd.collision or pd.distance <= 0.0 else "clearance"
            res.violations.append(
                VerifyViolation(
                    kind,
                    f"{pd.label}: distance {pd.distance * 1e3:.3f} mm < clearance_min {dmin * 1e3:g} mm",
                    where=pd.label,
                    value=pd.distance * 1e3,
                    limit=dmin * 1e3,
                    unit="mm",
                    **where,
                )
            )
            summ.violations += 1

    if qr_wp is not None:
        for i, q in enumerate(qr_wp):
            one(np.asarray(q, dtype=float), waypoint=i)
    proc = np.nonzero(prog.phase == "process")[0]
    if prog.q.shape[1] != setup.robot.n:
        return
    stride = 1
    if len(proc):
        spent = time.perf_counter() - t0
        per = spent / max(1, summ.checked) if summ.checked else 0.01
        left = max(0.0, budget_s - spent)
        stride = max(1, math.ceil(len(proc) * per / left)) if left > 0 else len(proc)
        picks = list(proc[::stride])
        if picks[-1] != proc[-1]:
            picks.append(proc[-1])
        for k in picks:
            one(prog.q[k], file="program.csv", line=prog.lines[k], sample=int(k))
    summ.worst = (worst if math.isfinite(worst) else rho) * 1e3
    summ.note = (
        f"exact geometry; {0 if qr_wp is None else len(qr_wp)} waypoints + every k-th of "
        f"{len(proc)} process samples (k = {stride}); pairs beyond {rho * 1e3:g} mm count as clear"
    )
    _check_motion_collisions(scene, prog, res, max(0.2, 0.2 * budget_s))


def _check_motion_collisions(scene, prog: _Program, res: VerifyResult, budget_s: float) -> None:
    """Approach and retract (ruckig moves outside the process): no checked pair in contact
    (``in_collision``, exact geometry with the closed-mesh containment test) at every k-th
    sample, k chosen for ``budget_s``. Clearance_min is a process requirement (DESIGN.md §3) and
    is not applied here; the process contact pair (held body | process tool) is not checked."""
    rows = np.nonzero(np.isin(prog.phase, ("approach", "retract")))[0]
    summ = CheckSummary(note="approach/retract: contact only (clearance_min applies to the process)")
    res.summary["motion_collision"] = summ
    if not len(rows):
        return
    t0 = time.perf_counter()
    k0 = int(rows[0])
    scene.in_collision(prog.q[k0])
    per = max(time.perf_counter() - t0, 1e-4)
    stride = max(1, math.ceil(len(rows) * per / budget_s))
    picks = sorted(set(rows[::stride].tolist()) | {int(rows[-1])})
    for k in picks:
        hits = scene.in_collision(prog.q[k])
        summ.checked += 1
        for a, b in hits:
            summ.violations += 1
            res.violations.append(
                VerifyViolation(
                    "collision",
                    f"{a}|{b} in contact during the {prog.phase[k]} (t = {prog.t[k]:.6f} s)",
                    "program.csv",
                    line=prog.lines[k],
                    sample=int(k),
                    where=f"{a}|{b}",
                )
            )
    summ.note += f"; every k-th of {len(rows)} samples (k = {stride})"


# -- controller files ---------------------------------------------------------------------


def _controller_files(job_dir: Path) -> list[Path]:
    """The controller programs of the folder (a split program by its main module, a KRL
    program by its .src)."""
    files = sorted(
        p
        for p in job_dir.iterdir()
        if p.is_file()
        and p.name.startswith("program")
        and p.name not in _TABLES
        and not p.name.startswith(".")
        and ".tmp" not in p.name
    )
    names = {p.name for p in files}
    out = []
    for p in files:
        m = _PART.match(p.name)
        if m and any(f"{m.group('base')}{s}" in names for s in (".mod", ".src")):
            continue  # a part of a split program: read through its main module
        if p.suffix.lower() == ".dat" and p.with_suffix(".src").name in names:
            continue  # read with its .src
        if p.suffix.lower() in (".html", ".htm", ".png", ".svg", ".txt", ".log"):
            continue
        out.append(p)
    return out


def _check_programs(
    job_dir: Path, report: dict, prog: _Program, amax: np.ndarray | None, res: VerifyResult
) -> None:
    summ = CheckSummary(unit="deg", note="largest |knot − program.csv| over all files")
    res.summary["programs"] = summ
    present = {p.name for p in job_dir.iterdir()}
    for name in report.get("outputs", []):
        if name not in present:
            res.violations.append(
                VerifyViolation(
                    "output_missing",
                    "listed in report.json outputs but not in the folder",
                    name,
                )
            )
            summ.violations += 1
    eps_csv = WRITERS["csv"].joint_precision_rad
    if len(prog.t) > 1:
        dt = float(np.median(np.diff(prog.t)))
    else:
        dt = 1.0
    acc = amax if amax is not None and len(amax) == prog.q.shape[1] else None
    if acc is None and len(prog.t) > 2:
        acc = np.max(np.abs(np.diff(prog.q, 2, axis=0)), axis=0) / dt**2
    worst = 0.0
    files = _controller_files(job_dir)
    for f in files:
        summ.checked += 1
        try:
            fmt = program_format(f)
            t_k, q_k = parse_program(f)
        except InputError as exc:
            res.violations.append(VerifyViolation("program_unreadable", str(exc), f.name))
            summ.violations += 1
            continue
        before = len(res.violations)
        knot_lines = _knot_lines(f, fmt, len(q_k))
        worst = max(worst, _compare(f.name, WRITERS[fmt], t_k, q_k, prog, dt, eps_csv, acc, res, knot_lines))
        summ.violations += len(res.violations) - before
    summ.worst = math.degrees(worst)
    summ.note = f"{len(files)} files; largest |knot − program.csv|"


def _compare(
    name: str,
    writer,
    t_k: np.ndarray | None,
    q_k: np.ndarray,
    prog: _Program,
    dt: float,
    eps_csv: float,
    amax: np.ndarray | None,
    res: VerifyResult,
    knot_lines: list[int] | None = None,
    max_listed: int = 20,
) -> float:
    """Compare one parsed controller file with program.csv; returns the largest deviation (rad)."""
    q_k = np.atleast_2d(np.asarray(q_k, dtype=float))
    n = prog.q.shape[1]
    if q_k.shape[1] != n:
        res.violations.append(
            VerifyViolation(
                "program_mismatch",
                f"{q_k.shape[1]} joints per knot, program.csv has {n}",
                name,
            )
        )
        return math.inf
    eps = writer.joint_precision_rad + eps_csv + 1e-12
    T = prog.t
    if t_k is None:
        ref, allow = _match_sequence(q_k, prog.q, eps)
        if ref is None:
            res.violations.append(
                VerifyViolation(
                    "program_mismatch",
                    f"its {len(q_k)} joint vectors are not the program's rows in order",
                    name,
                )
            )
            return math.inf
    else:
        t_k = np.asarray(t_k, dtype=float)
        cum = np.minimum((np.arange(len(t_k)) + 1) * max(writer.time_precision_s, 1e-9), 0.25 * dt)
        idx = np.clip(np.searchsorted(T, t_k), 1, len(T) - 1) if len(T) > 1 else np.zeros(len(t_k), int)
        if len(T) > 1:
            idx = np.where(np.abs(T[idx - 1] - t_k) <= np.abs(T[idx] - t_k), idx - 1, idx)
        on_grid = np.abs(T[idx] - t_k) <= cum
        ref = np.empty_like(q_k)
        ref[on_grid] = prog.q[idx[on_grid]]
        off = ~on_grid
        allow = np.full(q_k.shape, eps)
        if np.any(off):
            tt = np.clip(t_k[off], T[0], T[-1])
            ref[off] = np.column_stack([np.interp(tt, T, prog.q[:, j]) for j in range(n)])
            if amax is not None:
                allow[off] += 3.0 * amax[None, :] * dt**2 / 8.0
        end = abs(float(t_k[-1]) - float(T[-1]))
        if end > cum[-1] + 1e-9:
            res.violations.append(
                VerifyViolation(
                    "program_time",
                    f"ends at t = {t_k[-1]:.6f} s, program.csv at {T[-1]:.6f} s",
                    name,
                    knot=len(t_k) - 1,
                    value=float(t_k[-1]),
                    limit=float(T[-1]),
                    unit="s",
                )
            )
        if len(t_k) > 1 and np.any(np.diff(t_k) < -1e-12):
            k = int(np.nonzero(np.diff(t_k) < -1e-12)[0][0]) + 1
            res.violations.append(
                VerifyViolation(
                    "program_time",
                    f"time goes back at t = {t_k[k]:.6f} s",
                    name,
                    knot=k,
                    value=float(t_k[k]),
                    unit="s",
                )
            )
    dev = np.abs(q_k - ref)
    bad = np.argwhere(dev > allow)
    listed = 0
    for k, j in bad:
        if listed >= max_listed:
            break
        listed += 1
        at = f" at t = {t_k[k]:.6f} s" if t_k is not None else ""
        res.violations.append(
            VerifyViolation(
                "program_mismatch",
                f"{prog.names[j]} = {math.degrees(q_k[k, j]):.4f} deg{at}, program.csv "
                f"{math.degrees(ref[k, j]):.4f} deg (|Δ| {math.degrees(dev[k, j]):.4g} deg > "
                f"{math.degrees(allow[k, j]):.2g} deg)",
                name,
                line=knot_lines[k] if knot_lines is not None else None,
                knot=int(k),
                where=prog.names[j],
                value=math.degrees(dev[k, j]),
                limit=math.degrees(allow[k, j]),
                unit="deg",
            )
        )
    if len(bad) > listed:
        res.violations.append(
            VerifyViolation(
                "program_mismatch",
                f"… and {len(bad) - listed} more knot values differ",
                name,
            )
        )
    return float(dev.max()) if dev.size else 0.0


_RAPID_MOVE = re.compile(r"^\s*MoveAbsJ\b")
_RAPID_CALL = re.compile(r"^\s*\w+_p\d+\s*;")
_FANUC_POS = re.compile(r"^\s*P\[\d+\]\s*\{")
_UR_MOVEJ = re.compile(r"^\s*movej\(")
_UR_LIST = re.compile(r"^\s*traj\d+\s*=\s*\[")


def _knot_lines(file: Path, fmt: str, count: int) -> list[int] | None:
    """1-based line of each knot's joint values in ``file`` (best effort: None for KRL, whose
    values are in the .dat, for split programs, and whenever the count does not match)."""
    try:
        if fmt in ("csv", "egm", "rsi"):
            lines = read_table(file)[2]
        else:
            text = file.read_text(encoding="utf-8").splitlines()
            if fmt == "rapid":
                if any(_RAPID_CALL.match(x) for x in text):
                    return None
                lines = [no for no, x in enumerate(text, start=1) if _RAPID_MOVE.match(x)]
            elif fmt == "fanuc":
                lines = [no for no, x in enumerate(text, start=1) if _FANUC_POS.match(x)]
            elif fmt == "urscript":
                lines = []
                for no, x in enumerate(text, start=1):
                    if _UR_MOVEJ.match(x) and not lines:
                        lines.append(no)
                    elif _UR_LIST.match(x):
                        lines += [no] * x.split("=", 1)[1].count("[", 1)
            else:
                return None
    except (OSError, UnicodeDecodeError, InputError):
        return None
    return lines if len(lines) == count else None


def _match_sequence(q_k: np.ndarray, q: np.ndarray, eps: float) -> tuple[np.ndarray | None, np.ndarray]:
    """Reference rows for a time-less program: the same rows when the counts agree, else the
    rows of q that the knots match in order (greedy), or None when they do not."""
    allow = np.full(q_k.shape, eps)
    if len(q_k) == len(q):
        return q.copy(), allow
    ref = np.empty_like(q_k)
    start = 0
    for k, row in enumerate(q_k):
        hit = None
        for m in range(start, len(q)):
            if np.all(np.abs(q[m] - row) <= eps):
                hit = m
                break
        if hit is None:
            return None, allow
        ref[k] = q[hit]
        start = hit + 1
    return ref, allow


# -- program end and phases ------------------------------------------------------------


def _check_program_end(setup, report: dict, prog: _Program, wp, res: VerifyResult) -> None:
    """program.csv is whole: phases in order and where waypoints.csv's timing puts them, and the
    program ends at rest at the retract's end pose (home) with the rows report.json states."""
    eps_q = WRITERS["csv"].joint_precision_rad
    eps_t = WRITERS["csv"].time_precision_s
    found: list[VerifyViolation] = []
    n = len(prog.t)
    ph = np.asarray(prog.phase).astype(str)
    starts = [0, *(np.nonzero(ph[1:] != ph[:-1])[0] + 1).tolist()]
    runs = [(ph[a], a, b) for a, b in zip(starts, [*starts[1:], n], strict=True)]
    expected = ["approach", "process", "retract"]
    names = [r[0] for r in runs]
    if not _has_phase_column(res.job_dir / "program.csv"):
        names = expected = []  # a program without phases: only its end is checked
    if names != expected:
        # the out-of-place rows: an unknown phase, or a run that is not its phase's longest
        longest = {nm: max((r for r in runs if r[0] == nm), key=lambda r: r[2] - r[1]) for nm in set(names)}
        unknown = [r for r in runs if r[0] not in expected]
        stray = unknown or [r for r in runs if r is not longest[r[0]]]
        row = stray[0][1] if stray else runs[0][1]
        what = f"unknown phase '{unknown[0][0][:40]}'; " if unknown else ""
        found.append(VerifyViolation(
            "phase",
            f"{what}expected the phases approach, process, retract, each once and in that order; got "
            f"{', '.join(nm[:40] for nm in names[:6])}{', ...' if len(names) > 6 else ''}",
            "program.csv", line=prog.lines[row], sample=row))
    rate = setup.cell.output.rate_hz if setup is not None else prog.rate_hz
    wp_t = wp[0]
    if names == expected and expected and rate:
        dt = 1.0 / rate
        tol = 2 * eps_t + 5e-7 + 1e-9  # program.csv's and waypoints.csv's (6 decimals) rounding
        _, p0, p1 = runs[1]
        t_first, t_last = prog.t[p0], prog.t[p1 - 1]
        if abs(wp_t[0] - t_first) > tol:
            found.append(VerifyViolation(
                "phase",
                f"waypoint 0 is met at t = {wp_t[0]:.6f} s (waypoints.csv), but the process starts at "
                f"t = {t_first:.6f} s", "program.csv", line=prog.lines[p0], sample=p0, waypoint=0,
                value=float(t_first), limit=float(wp_t[0]), unit="s"))
        if not (t_last - dt - tol < wp_t[-1] <= t_last + tol):
            found.append(VerifyViolation(
                "phase",
                f"the last waypoint is met at t = {wp_t[-1]:.6f} s (waypoints.csv), but the process's last "
                f"row is at t = {t_last:.6f} s (expected the first sample at or after it)",
                "program.csv", line=prog.lines[p1 - 1], sample=p1 - 1, waypoint=len(wp_t) - 1,
                value=float(t_last), limit=float(wp_t[-1]), unit="s"))
    last = n - 1
    if setup is not None and prog.q.shape[1] == setup.robot.n:
        home = np.asarray(setup.robot.home, dtype=float)
        off = np.abs(prog.q[-1] - home)
        if off.max() > 2 * eps_q + 1e-9:
            j = int(np.argmax(off))
            found.append(VerifyViolation(
                "program_end",
                f"the program ends {math.degrees(off[j]):.4g} deg from the retract's end pose (home) at "
                f"{setup.robot.joint_names[j]}: cut short?", "program.csv", line=prog.lines[last], sample=last,
                where=setup.robot.joint_names[j], value=float(off[j]), limit=2 * eps_q + 1e-9, unit="rad"))
        if n > 1 and rate:
            step = np.abs(prog.q[-1] - prog.q[-2])
            allow = np.asarray(setup.robot.acceleration, float) / rate**2 + 2 * eps_q
            if np.any(step > allow):
                j = int(np.argmax(step / allow))
                found.append(VerifyViolation(
                    "program_end",
                    f"the program does not end at rest: {setup.robot.joint_names[j]} moves "
                    f"{step[j] * rate:.4g} rad/s over the last step", "program.csv", line=prog.lines[last],
                    sample=last, where=setup.robot.joint_names[j], value=float(step[j] * rate),
                    limit=float(allow[j] * rate), unit="rad/s"))
    m = report.get("metrics") or {}
    if isinstance(m.get("samples"), int) and m["samples"] != n:
        found.append(VerifyViolation(
            "program_end", f"program.csv has {n} rows, report.json says {m['samples']}: cut or extended",
            "program.csv", line=prog.lines[last], sample=last, value=float(n), limit=float(m["samples"])))
    if isinstance(m.get("duration_s"), int | float) and abs(prog.t[-1] - m["duration_s"]) > 5e-5 + 2 * eps_t:
        found.append(VerifyViolation(
            "program_end", f"the program ends at t = {prog.t[-1]:.6f} s, report.json says {m['duration_s']} s",
            "program.csv", line=prog.lines[last], sample=last, value=float(prog.t[-1]),
            limit=float(m["duration_s"]), unit="s"))
    res.violations.extend(found)
    note = "phases approach/process/retract vs waypoints.csv times; ends at rest at home; rows and duration"
    if setup is None:
        note += " (home and rest skipped: the job's inputs could not be loaded)"
    res.summary["program_end"] = CheckSummary(n, len(found), note=note)


def _has_phase_column(file: Path) -> bool:
    with open(file, encoding="utf-8") as fh:
        for raw in fh:
            if raw.strip() and not raw.startswith("#"):
                return "phase" in [c.strip() for c in raw.strip().split(",")]
    return False
