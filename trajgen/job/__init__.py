"""One job, end to end: load → seed → integrate → retime → programs → report (paper Fig. 9).

``run_job`` is the single entry point that the CLI, the batch front end and the
benchmarks call. It never prints and never exits: it returns a :class:`JobResult`
(status ``ok`` / ``not_converged`` / ``error``) and always writes ``report.json``.
Input errors raise :class:`~trajgen.errors.InputError` *after* the report is written.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path

from trajgen import __version__
from trajgen.diagnosis import diagnose, precheck, reach_outcome
from trajgen.errors import InputError, NotConvergedError
from trajgen.failures import report_failures
from trajgen.fileio import atomic_write_text
from trajgen.inputs.build import Setup, build_setup
from trajgen.inputs.pathcheck import annotate_failures
from trajgen.inputs.request import JobRequest  # re-exported: trajgen.job.JobRequest is the public name
from trajgen.job.assembly import assemble
from trajgen.job.knots import REFINE_REACH, REFINE_ROUNDS, between_knots, ringing_stretches
from trajgen.job.report_json import base_report, dump, input_hashes, metrics, summary_line
from trajgen.jobfiles.layout import METRICS_CSV, PROGRAM_BASENAME, REPORT_JSON, WAYPOINTS_CSV
from trajgen.jobfiles.staging import OutputError, StagedFolder, is_disk_error, output_error
from trajgen.jobfiles.tables import clear_program_files, metrics_csv, waypoints_csv
from trajgen.model.trajectory import JointTrajectory
from trajgen.programs import write_programs
from trajgen.programs.controllers import CONTROLLERS
from trajgen.programs.decimation import ProgramTooFast
from trajgen.programs.io import io_events_report, plan_events
from trajgen.programs.sensitivity import contact_budget, contact_sensitivity
from trajgen.report.causes import view_target
from trajgen.solve.integrator import IntegrationResult
from trajgen.solve.plan import plan
from trajgen.verify import verify_job


@dataclass
class JobResult:
    status: str  # ok | not_converged | error
    exit_code: int  # 0 | 3 | 2 (input) | 1 (internal)
    out: Path
    report: dict
    timings: dict[str, float] = field(default_factory=dict)
    steps: int = 0
    message: str = ""


def run_job(req: JobRequest) -> JobResult:
    """Run one job and write its output folder (DESIGN.md §4.3) as one unit.

    The job is written into a hidden folder beside ``req.out`` and swapped in at the end
    (:mod:`trajgen.jobfiles.staging`). An input error leaves an existing folder exactly as it was
    (a new one gets the error's report.json); an internal error, an interrupt (SIGINT, SIGTERM) or
    a full disk leaves the previous folder as it was (the last raises
    :class:`~trajgen.jobfiles.staging.OutputError`, exit 2). A job that is not ok keeps the earlier
    ok job's outputs in ``previous/`` (named in report.json, DESIGN.md §4.5).
    """
    if not req.staged:
        return _run_job(req, Path(req.out))
    stage = StagedFolder(Path(req.out))
    folder = stage.open()
    try:
        res = _run_job(req, folder)
        if res.status != "ok":
            kept = stage.keep_previous()
            if kept is not None:
                res.report["previous"] = kept
                atomic_write_text(folder / REPORT_JSON, dump(res.report))
    except OutputError:
        stage.discard()
        raise
    except InputError as exc:
        if stage.holds_a_job():  # exit 2 leaves the folder there exactly as it was (DESIGN.md §4.5)
            stage.discard()
            raise
        try:
            _ensure_error_report(folder, req, exc)
        except OSError as err:  # not even the error's report fits
            stage.discard()
            raise output_error(err, stage.final) from None
        stage.commit()  # the error's report.json is this run's job, in a new folder
        raise
    except OSError as exc:
        stage.discard()
        if is_disk_error(exc, folder):
            raise output_error(exc, stage.final) from None
        raise
    except BaseException:
        stage.discard()
        raise
    stage.commit()
    res.out = Path(req.out)
    return res


def _ensure_error_report(out: Path, req: JobRequest, exc: InputError) -> None:
    """An input error found after the load still leaves report.json (status error), no program."""
    try:
        status = json.loads((out / REPORT_JSON).read_text()).get("status")
    except (OSError, ValueError, AttributeError):
        status = None
    if status != "error":
        report = base_report(req, input_hashes(req), "error")
        report["error"] = {"kind": "input", "message": str(exc)}
        _finish_failed(out, report, req=req)


def _run_job(req: JobRequest, out: Path) -> JobResult:
    """The job's stages, written into ``out`` (the staging folder, or the batch's own)."""
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    inputs = input_hashes(req)
    try:
        setup = build_setup(req)
    except InputError as exc:
        report = base_report(req, inputs, "error")
        report["error"] = {"kind": "input", "message": str(exc)}
        _finish_failed(out, report, req=req)
        raise
    timings["load"] = time.perf_counter() - t0
    setup.integrator.on_waypoint = req.on_waypoint
    inputs.update(setup.extra_inputs)

    # the fast reach check and the path's own figures, before the local starts (trajgen.diagnosis)
    t1 = time.perf_counter()
    _stage(req, "loaded", {"starts": 1 + len(setup.robot_seeds)})
    _stage(req, "reach")
    pre = precheck(setup, req.path, on_warning=req.on_warning)
    timings["reach"] = time.perf_counter() - t1
    t1 = time.perf_counter()
    blocked = pre.blocked and req.reach_check
    outcome = reach_outcome(setup, pre) if blocked else plan(setup, req.global_search, on_stage=req.on_stage)
    result = outcome.result
    timings["integrate"] = time.perf_counter() - t1
    timings.update({f"integrate_{k}": v for k, v in outcome.timings.items()})
    report = base_report(req, inputs, "ok", setup)
    report["metrics"] = metrics(setup, result)
    report["adaptations"] = list(result.adaptations)  # the retiming may add its own
    report["global_search"] = outcome.summary()
    report.update({"warnings": pre.warnings, "path_quality": pre.quality, "reach": pre.reach.summary(), "causes": []})
    clear_program_files(out)
    metrics_text = metrics_csv(setup, result)
    mapped = viewed = False  # the map and views are written (the views again for a failed job)

    def diagnostics(failed: bool) -> None:
        """The report's feasibility map and 3-D views (``req.feasibility_map``) and the playback of the
        waypoints reached: they need the model, so they are computed here and drawn by trajgen.report."""
        nonlocal mapped, viewed
        if not req.report_html:
            return
        # the map and the views need matplotlib, trimesh, the integrator: imported for them only
        from trajgen.report.playback import write_playback
        from trajgen.report.view3d import render_cell_views
        from trajgen.solve.feasibility import compute_feasibility, worst_waypoint

        t_f = time.perf_counter()
        if not mapped and (req.feasibility_map == "always" or (failed and req.feasibility_map == "auto")):
            if not blocked:  # out of reach: no virtual-joint value holds the contact, nothing to map
                compute_feasibility(setup, result, out)
            mapped = True
            viewed = False
        if mapped and not viewed:  # a failed job's views show the first cause's worst waypoint, its bodies red
            target = view_target(report) if failed else None
            worst = target[:2] if target else worst_waypoint(result)
            render_cell_views(setup, result, out, worst, highlight=target[2] if target else ())
            viewed = failed
        if failed:
            write_playback(setup, result, out)  # the waypoints reached (an ok job's is the program's)
        timings["feasibility"] = timings.get("feasibility", 0.0) + time.perf_counter() - t_f

    if req.feasibility_map == "always":
        diagnostics(failed=False)

    def not_converged(failures: list) -> JobResult:
        """Report the failures (converted to report.json's mm and degrees), keep the diagnostics,
        leave no program."""
        report["status"] = "not_converged"
        report["failures"] = annotate_failures(setup.path, report_failures(failures))
        try:  # one entry per thing to change; a defect here must not hide the failures themselves
            report["causes"] = diagnose(setup, report["failures"], pre, result)
        except Exception as exc:  # noqa: BLE001 (logged with its traceback, named in report.json)
            logging.getLogger("trajgen").exception("the diagnosis of the failures failed")
            report["causes_error"] = f"{type(exc).__name__}: {exc}"
        diagnostics(failed=True)  # after the causes: the views show the first cause's worst waypoint
        atomic_write_text(out / METRICS_CSV, metrics_text)
        _finish_failed(out, report, keep_metrics=True, req=req)
        timings["total"] = time.perf_counter() - t0
        return JobResult("not_converged", 3, out, report, timings, result.steps, summary_line(report))

    if outcome.diagnosis:
        return not_converged(outcome.failures)

    # toppra (and the matplotlib it imports) is heavy: loaded only when a job gets as far as retiming
    from trajgen.retime.toppra_stretch import retime_process

    between = between_knots(setup, result.q)
    refine: list[tuple[float, float]] = []  # stretches (s, m) where the spline gets shape-keeping knots
    formats = req.formats or setup.cell.output.formats
    if "csv" not in formats:
        formats = ["csv", *formats]
    options = {
        "rapid_max_lines": setup.cell.output.rapid_max_lines,
        "krl_max_lines": setup.cell.output.krl_max_lines,
    }
    speed = 1.0  # the process's speeds and limits scaled, where a move-based format asks for it
    refined = 0  # refinement rounds verify asked for so far
    for attempt in range(REFINE_ROUNDS + 1 + len(CONTROLLER_FIT)):
        t2 = time.perf_counter()
        _stage(req, "retime")
        try:
            timing = retime_process(
                setup.s_mm * 1e-3,
                result.q[:, : setup.robot.n],
                setup.robot.velocity * speed,
                setup.robot.acceleration * speed**2,
                setup.feed_speed * speed,
                setup.cell.output.rate_hz,
                lower=setup.robot.lower,
                upper=setup.robot.upper,
                between=between,
                refine=refine,
            )
            traj = assemble(setup, timing, provenance(setup, req), result.q[0], result.q[-1])
            _program_inputs(setup, result, traj, formats)
        except NotConvergedError as exc:
            timings["retime"] = timings.get("retime", 0.0) + time.perf_counter() - t2
            return not_converged(exc.failures)
        timings["retime"] = timings.get("retime", 0.0) + time.perf_counter() - t2

        t3 = time.perf_counter()
        _stage(req, "write")
        if attempt:
            clear_program_files(out, keep_metrics=True, keep_extras=True)  # the refused program: fewer parts, maybe
        summary: list[dict] = []
        try:
            written = write_programs(traj, out, formats, PROGRAM_BASENAME, options, summary=summary)
        except ProgramTooFast as exc:  # its chords of the shortest segment leave the path: slower, they may not
            fit = next((f for f in CONTROLLER_FIT if f < speed - 1e-12), None)
            if fit is None:
                raise InputError(exc.detail, None if req.formats else setup.cell.file,
                                 key="--format" if req.formats else exc.key) from None
            speed = fit
            report["adaptations"].append({"waypoint": 0, "s_mm": 0.0, "event": "controller_fit",
                                          "cause": exc.detail.split(":")[0], "t_s": round(exc.worst_t, 3),
                                          "speed_scale": speed})
            timings["write"] = timings.get("write", 0.0) + time.perf_counter() - t3
            continue
        except InputError as exc:  # a format that cannot hold this program: the cell's (or --format's) choice
            if exc.file is not None:
                raise
            raise InputError(exc.detail, None if req.formats else setup.cell.file,
                             key="--format" if req.formats else exc.key) from None
        report["formats"], report["io_events"] = summary, io_events_report(traj)
        atomic_write_text(out / WAYPOINTS_CSV, waypoints_csv(setup, result, traj))
        atomic_write_text(out / METRICS_CSV, metrics_text)
        m = report["metrics"]
        m["duration_s"] = round(traj.duration, 4)
        m["process_duration_s"] = round(timing.duration, 4)
        m["cycle_time_s"] = round(traj.duration, 4)
        m["feed_speed_share"] = round(timing.feed_share, 4)
        m["retime_attempts"] = timing.attempts
        m["samples"] = int(len(traj.t))
        report["outputs"] = sorted(p.name for p in written) + [METRICS_CSV, WAYPOINTS_CSV]
        atomic_write_text(out / REPORT_JSON, dump(report))
        timings["write"] = timings.get("write", 0.0) + time.perf_counter() - t3
        if not req.verify:
            break
        # the independent checker (trajgen verify) must pass before a job is declared ok; in this
        # process it reuses the robot model and the scene built above (the same result as the CLI's)
        t4 = time.perf_counter()
        _stage(req, "verify")
        try:
            check = verify_job(out, setup)
        except InputError as exc:  # the folder we just wrote is inconsistent: our bug
            raise RuntimeError(f"verification could not read the job just written: {exc}") from exc
        timings["verify"] = timings.get("verify", 0.0) + time.perf_counter() - t4
        report["verify"] = check.report_block()
        if check.ok:
            atomic_write_text(out / REPORT_JSON, dump(report))
            break
        stretches = ringing_stretches(check, setup.s_mm, REFINE_REACH * (refined + 1))
        if stretches is None or refined == REFINE_ROUNDS:
            return not_converged(check.failures())
        refine.extend((lo, hi) for lo, hi, _ in stretches)
        refined += 1
        report["adaptations"].extend(
            {"waypoint": j, "s_mm": float(setup.s_mm[j]), "event": "refine_knots"} for _, _, j in stretches
        )
    if req.report_html:  # the report's playback of program.csv, written once: the program that verified
        from trajgen.report.playback import write_playback  # pinocchio, trimesh: only with a report

        t3 = time.perf_counter()
        write_playback(setup, result, out, traj)
        timings["write"] = timings.get("write", 0.0) + time.perf_counter() - t3
    t5 = time.perf_counter()
    _stage(req, "report")
    _html(out, req)
    timings["report"] = time.perf_counter() - t5
    timings["total"] = time.perf_counter() - t0
    return JobResult("ok", 0, out, report, timings, result.steps, summary_line(report))


# ---------------------------------------------------------------------------------------


def _stage(req: JobRequest, name: str, info: dict | None = None) -> None:
    """Tell the request's ``on_stage`` (the progress bar) that the job enters stage ``name``
    (``loaded`` with ``info`` = ``{"starts": the local starts}`` once the job is built)."""
    if req.on_stage is None:
        return
    if info is None:
        req.on_stage(name)
    else:
        req.on_stage(name, info)


def _program_inputs(setup: Setup, result: IntegrationResult, traj: JointTrajectory, formats: list[str]) -> None:
    """What the writers need beside the motion: the tool's I/O events on the program's time axis
    (trajgen.programs.io) and, for a move-based format, how the process samples move the contact
    (trajgen.programs.sensitivity, for the decimation's budget)."""
    traj.events = plan_events(traj, setup.tool_spec.io, setup.passes)
    if any(CONTROLLERS[f].min_segment_s is not None for f in formats):
        st, recs = setup.integrator.settings, result.records
        traj.contact = contact_sensitivity(
            setup.task, setup.poses, result.q[:, setup.robot.n :], traj,
            contact_budget(st.tol_position, max(r.position_error for r in recs)),
            contact_budget(st.tol_orientation, max(r.orientation_error for r in recs)),
        )


#: the process's speed scales tried in turn when a move-based format's shortest segment cannot hold
#: the program's contact (a chord over a fixed time covers less of a slower motion)
CONTROLLER_FIT = (0.8, 0.6)


def provenance(setup: Setup, req: JobRequest) -> dict:
    """The programs' provenance header: the tool's version, the inputs' names and hashes, the robot
    and the tool (and the request's stamp)."""
    meta = {
        "tool_version": __version__,
        "cell": setup.cell.file.name,
        "cell_sha256": setup.hashes["cell"],
        "path": Path(req.path).name,
        "path_sha256": setup.hashes["path"],
        "robot": setup.robot.urdf.stem,
        "tool": setup.tool_spec.name,
    }
    if req.stamp:
        meta["stamp"] = req.stamp
    return meta


def _finish_failed(out: Path, report: dict, keep_metrics: bool = False, req: JobRequest | None = None) -> None:
    clear_program_files(out, keep_metrics=keep_metrics, keep_extras=keep_metrics)
    atomic_write_text(out / REPORT_JSON, dump(report))
    if req is not None:
        _html(out, req)


def _html(out: Path, req: JobRequest) -> None:
    """The job's report.html (skipped with ``--no-report``)."""
    if not req.report_html:
        return
    from trajgen.report.html import write_html_report

    write_html_report(out, name=req.name or Path(req.out).name)  # ``out`` may be the temporary folder
