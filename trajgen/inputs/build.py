"""From validated inputs to the objects of one job: robot, virtual mechanism, task, objectives.

Everything here is input-checked: a problem raises :class:`~trajgen.errors.InputError`
naming the file and key.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from trajgen.errors import InputError
from trajgen.fileio import sha256_file
from trajgen.inputs.cell import load_cell
from trajgen.inputs.pathcheck import check_path_for_cell
from trajgen.inputs.pathfile import PathData, read_path
from trajgen.model.bounds import MAX_PROGRAM_SAMPLES, MAX_SUB_STEPS
from trajgen.model.contact import ContactTask
from trajgen.model.geometry import frame_from_normal_tangent
from trajgen.model.robot import Robot, load_robot
from trajgen.model.scene import AttachedBody, CollisionScene, FixedBody, load_mesh
from trajgen.model.selfcollision import cell_disabled_links
from trajgen.model.settings import choice, integrator_fields, trust_bounds
from trajgen.model.spec import Cell, ToolSpec
from trajgen.model.tools import TOOL_TYPES, PointTool, VirtualMechanism
from trajgen.programs import WRITERS
from trajgen.programs.controllers import CONTROLLERS, fit_problem
from trajgen.programs.io import PASS_KEY, parse_pass_ranges
from trajgen.solve.integrator import IntegratorSettings, NullSpaceIntegrator, path_turn_allowance
from trajgen.solve.objectives import OBJECTIVES, BuildContext, objective_problem
from trajgen.solve.transfer import MAX_VIAS


@dataclass
class Setup:
    cell: Cell
    path: PathData
    robot: Robot
    tool_spec: ToolSpec
    tool: VirtualMechanism
    task: ContactTask
    integrator: NullSpaceIntegrator
    poses: list[pin.SE3]
    s_mm: np.ndarray
    feed_speed: np.ndarray  # m/s per waypoint
    qv_seeds: list[np.ndarray]
    robot_seeds: list[np.ndarray]
    hashes: dict[str, str]
    scene: object | None = None
    extra_inputs: dict = field(default_factory=dict)
    passes: list[tuple[int, int]] | None = None  # the path's raster passes (first, last waypoint), if it has them


def build_tool(spec: ToolSpec, type_override: str | None = None) -> VirtualMechanism:
    """The virtual mechanism of a tool spec, by the registry ``trajgen.model.tools.TOOL_TYPES``
    (``type_override="point"``: the baseline, the tool's surface frame frozen at its nominal contact)."""
    ttype = type_override or spec.type
    if ttype == "point" and spec.type != "point":
        # the round tool without its redundancy: its surface frame frozen at the nominal
        # contact (virtual joints at 0, or the nearest value in their range)
        real = build_tool(spec)
        return PointTool(frame=real.surface_frame(np.clip(np.zeros(real.n), real.lower, real.upper)))
    if ttype not in TOOL_TYPES:
        raise ValueError(f"unknown tool type {ttype}")
    kind = TOOL_TYPES[ttype]
    joints = [j for j in kind.JOINTS if j in spec.joint_ranges]
    lo = np.array([spec.joint_ranges[j][0] for j in joints])
    hi = np.array([spec.joint_ranges[j][1] for j in joints])
    return kind.from_spec(spec.params, joints, lo, hi)


def path_poses(path: PathData) -> list[pin.SE3]:
    """Contact frames F_i in the workpiece frame (m): z = −n, x = t, y = z × x."""
    return [
        frame_from_normal_tangent(path.points[i] * 1e-3, path.normals[i], path.tangents[i])
        for i in range(len(path))
    ]


def check_formats(cell: Cell, formats: list[str] | None, robot: Robot | None = None,
                  tool: ToolSpec | None = None, path: PathData | None = None, path_file: str | Path | None = None
                  ) -> list[tuple[int, int]] | None:
    """Every program format known and able to take the job, before any work: ``--format``'s
    (``formats``), else the cell's ``output.formats``.

    With the ``robot``: each format's controller takes its joints (:mod:`trajgen.programs.controllers`:
    a UR arm exactly six revolute joints, a RAPID jointtarget six robot and six external axes, …).
    With the ``tool``: each of its signals (``tools.NAME.io``) has an address in every format that
    needs one, its ``tolerance_s`` holds where the formats can put a switch (the nearest sample,
    a 4 ms stream row, FANUC's 8 ms ITP), and, with the ``path``, a signal switched per pass has
    a path with a pass structure. Returns the path's passes (None when it has none)."""
    file, key = (None, "--format") if formats else (cell.file, "output.formats")
    formats = formats or cell.output.formats
    bad = [f for f in formats if f not in WRITERS]
    if bad:
        raise InputError(f"unknown program format '{bad[0]}'; known formats: {', '.join(sorted(WRITERS))}",
                         file, key=key)
    if robot is not None:
        kinds = joint_kinds(robot)
        for f in formats:
            problem = fit_problem(f, list(robot.joint_names), kinds)
            if problem:
                raise InputError(f"format {f} cannot take the robot {robot.urdf.name}: {problem}", file, key=key)
    passes = None
    if path is not None and PASS_KEY in path.header:
        try:
            passes = parse_pass_ranges(path.header[PASS_KEY], len(path))
        except InputError as exc:
            raise InputError(exc.detail, path_file, key=PASS_KEY) from None
    if tool is not None:
        grid = max([0.5 / cell.output.rate_hz] + [0.002 for f in formats if f in ("egm", "rsi")]
                   + [0.004 for f in formats if f == "fanuc"])  # the farthest a format puts a switch
        for sig in tool.io:
            where = f"tools.{tool.name}.io.{sig.name}"
            if sig.tolerance < grid - 1e-12:
                raise InputError(f"expected at least {grid:g} s: the formats {', '.join(formats)} put a switch up to "
                                 f"{grid:g} s from its time (on their sample grid)", cell.file,
                                 key=f"{where}.tolerance_s")
            for f in formats:
                if CONTROLLERS[f].port is not None and f not in sig.ports:
                    raise InputError(f"no address for format {f} (asked for by {key}); expected signal: {{{f}: ...}}",
                                     cell.file, key=f"{where}.signal")
            if sig.per_pass and path is not None and passes is None:
                raise InputError(f"per_pass: the path {Path(path_file).name if path_file else ''} has no raster "
                                 f"passes (no '# {PASS_KEY}:' header line, which trajgen path raster writes)",
                                 cell.file, key=f"{where}.per_pass")
    return passes


def joint_kinds(robot: Robot) -> list[str]:
    """``revolute`` or ``prismatic`` for each of the robot's joints, in ``robot.joint_names`` order
    (pinocchio's joint models; a mimic joint has no coordinate of its own and is not one of them)."""
    out = []
    for nm in robot.joint_names:
        name = robot.model.joints[robot.model.getJointId(nm)].shortname()
        out.append("prismatic" if "Prismatic" in name or name.startswith("JointModelP") else "revolute")
    return out


def check_overrides(req) -> None:
    """The request's overrides of the cell's optimiser settings are known names (the cell's own
    are checked when it is loaded): ``objectives`` by the registry, ``strategy`` and
    ``global_search`` by their declarations (trajgen.model.settings)."""
    if req.objectives is not None and (problem := objective_problem(list(req.objectives))):
        raise InputError(problem, None, key="objectives")
    for key in ("strategy", "global_search"):
        value, known = getattr(req, key, None), choice(key).choices
        if key == "global_search":
            # the robustness suite's baseline: the sampled corridor alone (trajgen.solve.plan), a mode
            # of the Python API only (a cell cannot ask for it)
            known = (*known, "global_only")
        if value and value not in known:
            raise InputError(f"unknown {key} {value!r}; expected one of {list(known)}", None, key=key)


def build_setup(req) -> Setup:
    """Load and check everything a job needs (``req`` is a :class:`trajgen.job.JobRequest`)."""
    cell = load_cell(req.cell)
    check_formats(cell, getattr(req, "formats", None))
    check_overrides(req)
    path = read_path(req.path)
    tool_name = req.tool or cell.process.tool
    if tool_name not in cell.tools:
        raise InputError(
            f"unknown tool {tool_name!r}; the cell's tools are {sorted(cell.tools)}", cell.file, "tools"
        )
    spec = cell.tools[tool_name]
    rs = cell.robot
    robot = load_robot(
        rs.urdf,
        rs.flange,
        rs.base,
        home_rad=rs.home_rad,
        joints=rs.joints,
        locked_rad=rs.locked_rad,
        package_dirs=rs.package_dirs,
        velocity=rs.velocity_rad_s,
        acceleration=rs.acceleration_rad_s2,
        jerk=rs.jerk_rad_s3,
        source=cell.file,
        xacro_args=rs.xacro_args,
    )
    passes = check_formats(cell, getattr(req, "formats", None), robot, spec, path, req.path)
    if getattr(req, "check_path", True):  # frames it can follow, on its workpiece mesh (before the
        check_path_for_cell(path, cell, robot.n, req.path)  # scene: a wrong frame makes home collide)
    tool = build_tool(spec, req.tool_type)
    if cell.robot_holds == "workpiece":
        task = ContactTask(robot, tool, "workpiece", cell.workpiece.mount, spec.pose, spec.feed_angle, spec.tilt)
    else:
        task = ContactTask(robot, tool, "tool", spec.mount, cell.workpiece.pose, spec.feed_angle, spec.tilt)
    opt = cell.optimize
    wanted = req.objectives if req.objectives is not None else opt.objectives
    extra_inputs: dict = {}
    scene = build_scene(cell, spec, tool, robot, opt)
    if scene is not None:
        scene.check_home(robot.home)
    target = _TargetHolder(task)
    # every registered objective monitors, the wanted ones act (the registry's order, trajgen.solve.objectives)
    ctx = BuildContext(robot, tool, opt, scene, target.jacobian)
    available = {name: obj for name, make in OBJECTIVES.items() if (obj := make(ctx)) is not None}
    monitors = list(available.values())
    objectives = [available[o] for o in wanted if o in available]  # clearance needs a scene

    max_step, max_null = trust_bounds(robot.n, tool.prismatic)  # per step (trajgen.model.settings)
    tilt_tol = spec.tilt_tolerance
    if path.tilt_tol_deg is not None:
        tilt_tol = math.radians(float(np.min(path.tilt_tol_deg)))
    fields = integrator_fields(opt)  # the settings declared for the integrator (trajgen.model.settings)
    if req.strategy:
        fields["strategy"] = req.strategy
    settings = IntegratorSettings(
        **fields,
        weights=opt.weights,
        max_step=max_step,
        max_null_step=max_null,
        relax_rows=(3, 4) if tilt_tol > 0 else (),
        relax_tolerance=tilt_tol,
    )
    poses = path_poses(path)
    check_derived_sizes(cell, path, req.path, robot, poses, settings)
    hv = np.array([spec.inertia_of(j) for j in tool.joint_names])
    integrator = NullSpaceIntegrator(task, objectives, monitors, hv, settings)
    integrator.turn_allowance = path_turn_allowance(poses)
    integrator.path = poses
    integrator.on_target = target.set
    seeds = _virtual_seeds(tool, opt.seeds)
    s_mm = path.arc_length_mm()
    feed = np.full(len(path), cell.process.feed_speed) if path.speed is None else path.speed * 1e-3
    hashes = {"cell": sha256_file(cell.file), "path": sha256_file(Path(req.path))}
    extra_inputs["urdf"] = {"file": robot.urdf.name, "sha256": sha256_file(robot.urdf)}
    if cell.robot.srdf is not None:
        extra_inputs["srdf"] = {"file": cell.robot.srdf.name, "sha256": sha256_file(cell.robot.srdf)}
    if cell.workpiece.mesh is not None:
        extra_inputs["workpiece_mesh"] = {
            "file": cell.workpiece.mesh.file.name,
            "sha256": sha256_file(cell.workpiece.mesh.file),
        }
    return Setup(
        cell=cell,
        path=path,
        robot=robot,
        tool_spec=spec,
        tool=tool,
        task=task,
        integrator=integrator,
        poses=poses,
        s_mm=s_mm,
        feed_speed=feed,
        qv_seeds=seeds,
        robot_seeds=_robot_seeds(robot),
        hashes=hashes,
        scene=scene,
        extra_inputs=extra_inputs,
        passes=passes,
    )


def check_derived_sizes(
    cell: Cell, path: PathData, path_file, robot: Robot, poses: list[pin.SE3], settings: IntegratorSettings
) -> None:
    """Refuse, before any work, a job whose derived sizes would not fit (docs/limits.md).

    The integrator's sub-steps (arc length / ``optimize.step_mm``, rotation / 2°, per waypoint as
    the integrator counts them), the process program's samples (its shortest duration, at the feed
    speed everywhere, × ``output.rate_hz``) and the approach/retract moves' samples (their longest
    duration over the joints' full ranges at the velocity, acceleration and jerk limits).
    """
    if len(poses) > 1:
        t = np.array([p.translation for p in poses])
        dp = np.linalg.norm(np.diff(t, axis=0), axis=1)
        rot = np.array([p.rotation for p in poses])
        rel = np.einsum("kji,kjl->kil", rot[:-1], rot[1:])  # R_{i-1}^T R_i
        ang = np.arccos(np.clip((np.einsum("kii->k", rel) - 1.0) / 2.0, -1.0, 1.0))
        k = np.maximum(1, np.maximum(np.ceil(dp / settings.step), np.ceil(ang / settings.step_angle)))
        total = float(k.sum())
        if total > MAX_SUB_STEPS:
            raise InputError(
                f"the path needs {total:.3g} integrator sub-steps at step_mm = {settings.step * 1e3:g} "
                f"(at most {MAX_SUB_STEPS}); raise optimize.step_mm or split the path",
                cell.file, "optimize.step_mm",
            )
    rate = cell.output.rate_hz
    seg = np.diff(path.arc_length_mm())
    if path.speed is None:
        duration = float(seg.sum()) / (cell.process.feed_speed * 1e3)
        where: tuple = (cell.file, "process.feed_speed_mm_s")
    else:
        duration = float(np.sum(seg / np.maximum(path.speed[:-1], path.speed[1:])))
        where = (path_file, "speed")
    if duration * rate > MAX_PROGRAM_SAMPLES:
        raise InputError(
            f"the process alone would take {duration:.3g} s at the feed speed, {duration * rate:.3g} samples "
            f"at {rate:g} Hz (at most {MAX_PROGRAM_SAMPLES}); raise the feed speed, lower output.rate_hz "
            "or split the path",
            *where,
        )
    jerk = robot.jerk if robot.jerk is not None else 10.0 * robot.acceleration
    span = np.minimum(robot.upper - robot.lower, 4 * math.pi)
    leg = float(np.max(span / robot.velocity + robot.velocity / robot.acceleration + robot.acceleration / jerk))
    legs = 2 * (3 + MAX_VIAS)  # approach and retract: three legs each, plus planned via points (job.assembly)
    if legs * leg * rate > MAX_PROGRAM_SAMPLES:
        raise InputError(
            f"an approach or retract move could take {leg:.3g} s per leg, {legs * leg * rate:.3g} samples at "
            f"{rate:g} Hz (at most {MAX_PROGRAM_SAMPLES}); raise the velocity/acceleration/jerk limits",
            cell.file, "robot.velocity_limits_deg_s",
        )


class _TargetHolder:
    """The waypoint the integrator is working on, for objectives that need J(q) at other q."""

    def __init__(self, task: ContactTask) -> None:
        self.task = task
        self.P = pin.SE3.Identity()

    def set(self, P: pin.SE3) -> None:
        self.P = P

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.task.evaluate(q, self.P).jacobian


def build_scene(cell: Cell, spec: ToolSpec, tool: VirtualMechanism, robot: Robot, opt) -> CollisionScene | None:
    """The python-fcl scene: robot links, the held body, fixed tools and obstacles."""
    wp = cell.workpiece
    attached: list[AttachedBody] = []
    fixed: list[FixedBody] = []
    wp_mesh = load_mesh(wp.mesh, cell.file, "workpiece.mesh") if wp.mesh is not None else None
    for name, t in cell.tools.items():
        mech = tool if name == spec.name else build_tool(t)
        mesh = load_mesh(t.mesh, cell.file, f"tools.{name}.mesh") if t.mesh is not None else mech.collision_mesh()
        in_use = name == spec.name
        if cell.robot_holds == "workpiece":
            fixed.append(FixedBody(name, mesh, t.pose, process=in_use))
        elif in_use:
            attached.append(AttachedBody(name, mesh, t.mount, process=True, key=f"tools.{name}.mesh"))
    if wp_mesh is not None:
        if cell.robot_holds == "workpiece":
            attached.append(AttachedBody("workpiece", wp_mesh, wp.mount, process=True, file=wp.mesh.file))
        else:
            wp_mesh = _closed(wp_mesh, wp.mesh.file)  # held or fixed, the shoe needs an inside
            fixed.append(FixedBody("workpiece", wp_mesh, wp.pose, process=True, file=wp.mesh.file))
    if not attached and not fixed and not cell.obstacles:
        return None
    allowed = {frozenset(p) for p in opt.allowed_contacts}
    _check_contact_names(cell, opt.allowed_contacts, robot, fixed, attached)
    return CollisionScene.build(
        robot, cell.obstacles, attached, fixed, allowed, opt.clearance_influence, source=cell.file,
        disabled_links=cell_disabled_links(cell, robot),
    )


def _closed(mesh, file: Path):
    """The workpiece mesh closed (small holes filled, as the scene does for held bodies), or an
    InputError naming it: a penetration of an open surface has no inside."""
    import trimesh

    if mesh.is_watertight:
        return mesh
    mesh = mesh.copy()
    trimesh.repair.fill_holes(mesh)
    if not mesh.is_watertight:
        raise InputError(
            "the workpiece mesh is not closed (watertight) even after filling small holes; expected a "
            "closed surface for collision checking", file, "workpiece.mesh",
        )
    return mesh


def _check_contact_names(cell: Cell, pairs, robot: Robot, fixed, attached) -> None:
    """``optimize.allowed_contacts`` may only name bodies of the cell: links with collision
    geometry, ``workpiece``, the tools and the obstacles."""
    import re

    names = {re.sub(r"_\d+$", "", go.name) for go in robot.collision_model.geometryObjects}
    names |= {"workpiece", *cell.tools, *(o.name for o in cell.obstacles)}
    names |= {b.name for b in (*fixed, *attached)}
    for i, pair in enumerate(pairs):
        unknown = [n for n in pair if n not in names]
        if unknown:
            known = sorted(names)
            shown = ", ".join(known[:40]) + (", …" if len(known) > 40 else "")
            raise InputError(
                f"pair {i + 1} names {unknown[0][:60]!r}, which is not a body of the cell; the bodies are: {shown}",
                cell.file, "optimize.allowed_contacts",
            )


def _robot_seeds(robot: Robot) -> list[np.ndarray]:
    """Extra start guesses: the last joint (the flange roll) turned by ±90° and ±180° from home.

    A closed path around the shoe turns the flange by a full revolution; whether that fits in
    the roll joint's range depends on where it starts, which the local null-space method
    cannot see ahead. The seeds inside the range are tried, the best run is kept.
    """
    seeds = []
    j = robot.n - 1
    for off in (-math.pi / 2, math.pi / 2, -math.pi, math.pi):
        q = robot.home.copy()
        q[j] += off
        if robot.lower[j] <= q[j] <= robot.upper[j]:
            seeds.append(q)
    return seeds


def _virtual_seeds(tool: VirtualMechanism, count: int) -> list[np.ndarray]:
    """Seeds for the virtual joints: mid-range first, then spread over the first joint's range."""
    base = tool.neutral()
    seeds = [base]
    if tool.n == 0:
        return seeds
    lo, hi = tool.lower[0], tool.upper[0]
    for k in range(1, count):
        frac = (k + 1) // 2 / (count // 2 + 1) * (1 if k % 2 else -1)
        s = base.copy()
        s[0] = base[0] + frac * 0.5 * (hi - lo)
        seeds.append(s)
    return seeds
