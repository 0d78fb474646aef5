"""The cell file (DESIGN.md §4.2): robot, tools, workpiece, obstacles, process, optimiser, output.

Read with ``yaml.safe_load`` only. Every key is validated; unknown keys, missing keys,
wrong shapes or units are :class:`~trajgen.errors.InputError` naming the file and the key.
YAML lengths are mm and angles degrees; the objects built here are SI (m, rad).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
import yaml

from .errors import InputError
from .geometry import pose_se3


@dataclass
class MeshRef:
    """A mesh file and the unit its vertices are in (``mm`` or ``m``)."""

    file: Path
    units: str = "mm"

    @property
    def scale(self) -> float:
        """Factor from file units to metres."""
        return 1e-3 if self.units == "mm" else 1.0


@dataclass
class ObstacleSpec:
    """A fixed obstacle in the world.

    ``kind`` is ``box`` (``size`` = full edge lengths x, y, z in m), ``cylinder``
    (``size`` = radius, length in m; axis = local z), ``sphere`` (``size`` = radius in m)
    or ``mesh`` (``mesh`` set). ``pose`` is world_T_obstacle (the shape's centre).
    """

    name: str
    kind: str
    pose: pin.SE3
    size: np.ndarray | None = None
    mesh: MeshRef | None = None


@dataclass
class ToolSpec:
    """A process tool (DESIGN.md §2 tool library). Lengths m, angles rad.

    ``params``: type-specific dimensions in m (``R``, ``r`` for torus; ``r``, ``L`` for
    cylinder; none for axisymmetric/point). ``joint_ranges``: virtual joint name →
    (lower, upper) in rad or m. ``pose`` (world_T_tool) when the tool is fixed in the
    world, ``mount`` (flange_T_tool) when it is on the flange.
    """

    name: str
    type: str
    params: dict[str, float]
    joint_ranges: dict[str, tuple[float, float]]
    pose: pin.SE3 | None = None
    mount: pin.SE3 | None = None
    feed_angle: float = 0.0
    tilt: float = 0.0
    tilt_tolerance: float = 0.0
    mesh: MeshRef | None = None
    virtual_inertia: float | dict[str, float] = 1e-3  # H_v: one value, or one per virtual joint name

    def inertia_of(self, joint: str) -> float:
        """H_v of one virtual joint (kg m² for angles, kg for lengths: it only weights the inverse)."""
        if isinstance(self.virtual_inertia, dict):
            return float(self.virtual_inertia.get(joint, 1e-3))
        return float(self.virtual_inertia)


@dataclass
class WorkpieceSpec:
    """The shoe (last). ``mount`` = flange_T_workpiece (robot holds it) or ``pose`` =
    world_T_workpiece (fixed in the world)."""

    mesh: MeshRef | None
    mount: pin.SE3 | None = None
    pose: pin.SE3 | None = None


@dataclass
class RobotSpec:
    urdf: Path
    package_dirs: list[Path]
    base: pin.SE3
    flange: str
    joints: list[str] | None
    locked_rad: dict[str, float]
    home_rad: np.ndarray
    velocity_rad_s: np.ndarray | None
    acceleration_rad_s2: np.ndarray | None
    jerk_rad_s3: np.ndarray | None
    xacro_args: dict[str, str] = field(default_factory=dict)  # robot.urdf is a .xacro: its arguments


@dataclass
class OptimizeSpec:
    """Redundancy-resolution settings (DESIGN.md §3), SI."""

    strategy: str = "most_critical"
    objectives: list[str] = field(default_factory=lambda: ["joint_limits"])
    weights: dict[str, float] = field(default_factory=dict)
    joint_limit_margin: float = np.radians(10.0)
    clearance_min: float = 0.005
    clearance_influence: float = 0.060
    manipulability_min: float = 0.01
    singularity_wrist_only: bool = False
    max_joint_step: float = np.radians(5.0)
    tol_position: float = 1e-4
    tol_orientation: float = np.radians(0.1)
    step: float = 0.002
    gain: float = 1.0
    null_gain: float = 1.0
    correction_null_steps: str = "all"  # "all" | "sub_steps": which corrections at a waypoint take the null step
    max_iterations: int = 60
    seeds: int = 1
    allowed_contacts: list[tuple[str, str]] = field(default_factory=list)


@dataclass
class OutputSpec:
    rate_hz: float = 250.0
    formats: list[str] = field(default_factory=lambda: ["csv"])
    rapid_max_lines: int = 5000
    krl_max_lines: int = 1400


@dataclass
class ProcessSpec:
    tool: str
    feed_speed: float  # m/s
    approach: float = 0.05  # m: lift-off distance of the approach/retract via points (0: none)


@dataclass
class Cell:
    """A validated cell. ``file`` is the YAML it came from (for messages and hashes)."""

    file: Path
    name: str
    robot: RobotSpec
    robot_holds: str  # "workpiece" or "tool"
    workpiece: WorkpieceSpec
    tools: dict[str, ToolSpec]
    obstacles: list[ObstacleSpec]
    process: ProcessSpec
    optimize: OptimizeSpec
    output: OutputSpec


# ---------------------------------------------------------------------------------------
# parsing and validation
# ---------------------------------------------------------------------------------------

TOOL_JOINTS = {
    "torus": ("phi", "gamma"),
    "cylinder": ("phi", "s"),
    "axisymmetric": ("theta", "d"),
    "point": (),
}
OBJECTIVES = ("joint_limits", "clearance", "singularity", "orientation")
FORMATS_HINT = "csv, json, rapid, krl, urscript, fanuc, egm, rsi"


def _looks_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


class _Section:
    """A mapping from the YAML with its dotted key path, for precise error messages."""

    def __init__(self, data, file: Path, path: str) -> None:
        self.file = file
        self.path = path
        if not isinstance(data, dict):
            raise InputError(f"expected a mapping, got {type(data).__name__}", file, path or "(top level)")
        self.data = data

    def key(self, k: str) -> str:
        return f"{self.path}.{k}" if self.path else k

    def err(self, k: str, msg: str) -> InputError:
        return InputError(msg, self.file, self.key(k))

    def allow(self, *keys: str) -> None:
        unknown = sorted(set(self.data) - set(keys))
        if unknown:
            raise InputError(
                f"unknown key(s) {unknown}; allowed here: {sorted(keys)}", self.file, self.key(unknown[0])
            )

    def has(self, k: str) -> bool:
        return k in self.data and self.data[k] is not None

    def raw(self, k: str, required: bool = True, default=None):
        if k not in self.data or self.data[k] is None:
            if required:
                raise self.err(k, "missing required key")
            return default
        return self.data[k]

    def section(self, k: str, required: bool = True) -> _Section | None:
        v = self.raw(k, required)
        return None if v is None else _Section(v, self.file, self.key(k))

    def string(self, k: str, required: bool = True, default: str | None = None, choices=None) -> str:
        v = self.raw(k, required, default)
        if v is None:
            return v
        if not isinstance(v, str) or not v:
            raise self.err(k, f"expected a non-empty string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.err(k, f"expected one of {list(choices)}, got {v!r}")
        return v

    def number(
        self, k: str, required: bool = True, default: float | None = None, lo=None, hi=None, lo_open=False
    ) -> float:
        v = self.raw(k, required, default)
        if v is None:
            return v
        if isinstance(v, str) and _looks_numeric(v):
            raise self.err(
                k, f"expected a number, got the text {v!r} (YAML reads 1e-4 as text: write 1.0e-4)"
            )
        if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
            raise self.err(k, f"expected a finite number, got {v!r}")
        v = float(v)
        if lo is not None and (v < lo or (lo_open and v <= lo)):
            raise self.err(k, f"expected a number {'>' if lo_open else '>='} {lo}, got {v:g}")
        if hi is not None and v > hi:
            raise self.err(k, f"expected a number <= {hi}, got {v:g}")
        return v

    def integer(self, k: str, required: bool = True, default: int | None = None, lo=None) -> int:
        v = self.raw(k, required, default)
        if v is None:
            return v
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.err(k, f"expected an integer, got {v!r}")
        if lo is not None and v < lo:
            raise self.err(k, f"expected an integer >= {lo}, got {v}")
        return v

    def boolean(self, k: str, default: bool) -> bool:
        v = self.raw(k, False, default)
        if not isinstance(v, bool):
            raise self.err(k, f"expected true or false, got {v!r}")
        return v

    def vector(self, k: str, size: int | None, required: bool = True, positive: bool = False):
        v = self.raw(k, required)
        if v is None:
            return None
        what = f"a list of {size} numbers" if size else "a list of numbers"
        if not isinstance(v, list) or (size is not None and len(v) != size) or not v:
            raise self.err(k, f"expected {what}, got {v!r}")
        if any(isinstance(x, bool) or not isinstance(x, int | float) or not np.isfinite(x) for x in v):
            raise self.err(k, f"expected {what}, got {v!r}")
        arr = np.asarray(v, dtype=float)
        if positive and np.any(arr <= 0):
            raise self.err(k, f"expected positive numbers, got {v!r}")
        return arr

    def string_list(self, k: str, required: bool = True, choices=None) -> list[str] | None:
        v = self.raw(k, required)
        if v is None:
            return None
        if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
            raise self.err(k, f"expected a list of strings, got {v!r}")
        if choices is not None:
            bad = [x for x in v if x not in choices]
            if bad:
                raise self.err(k, f"unknown value(s) {bad}; expected some of {list(choices)}")
        return list(v)

    def file_path(self, k: str, required: bool = True) -> Path | None:
        v = self.string(k, required)
        if v is None:
            return None
        p = (self.file.parent / v).resolve()
        if not p.is_file():
            raise self.err(k, f"file not found: {v} (resolved to {p})")
        return p

    def pose(self, k: str, required: bool = True) -> pin.SE3 | None:
        s = self.section(k, required)
        if s is None:
            return None
        s.allow("xyz", "rpy_deg")
        xyz = s.vector("xyz", 3)
        rpy = s.vector("rpy_deg", 3, required=False)
        rpy = np.zeros(3) if rpy is None else rpy
        return pose_se3(xyz * 1e-3, np.radians(rpy))

    def range_pair(self, k: str, value, scale: float) -> tuple[float, float]:
        if (
            not isinstance(value, list)
            or len(value) != 2
            or any(isinstance(x, bool) or not isinstance(x, int | float) for x in value)
        ):
            raise self.err(k, f"expected a range [min, max], got {value!r}")
        lo, hi = float(value[0]) * scale, float(value[1]) * scale
        if not lo < hi:
            raise self.err(k, f"expected min < max, got {value!r} (empty or inverted range)")
        return lo, hi


def load_cell(file: str | Path) -> Cell:
    """Read and validate a cell YAML file (safe loader only)."""
    file = Path(file).resolve()
    if not file.is_file():
        raise InputError("cell file not found", file)
    try:
        data = yaml.safe_load(file.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else None
        raise InputError(f"not valid YAML: {getattr(exc, 'problem', exc)}", file, line=line) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read: {exc}", file) from None
    top = _Section(data, file, "")
    top.allow(
        "name", "robot", "robot_holds", "workpiece", "tools", "obstacles", "process", "optimize", "output"
    )
    name = top.string("name")
    robot = _robot(top.section("robot"))
    holds = top.string("robot_holds", choices=("workpiece", "tool"))
    workpiece = _workpiece(top.section("workpiece"), holds)
    tools_sec = top.section("tools")
    if not tools_sec.data:
        raise InputError("expected at least one tool", file, "tools")
    tools = {k: _tool(tools_sec, k, holds) for k in tools_sec.data}
    obstacles = _obstacles(top, file)
    process = _process(top.section("process"), tools)
    optimize = _optimize(top.section("optimize", required=False))
    output = _output(top.section("output", required=False))
    return Cell(file, name, robot, holds, workpiece, tools, obstacles, process, optimize, output)


def _robot(s: _Section) -> RobotSpec:
    s.allow(
        "urdf", "package_dirs", "base", "flange", "joints", "locked_deg", "home_deg",
        "velocity_limits_deg_s", "acceleration_limits_deg_s2", "jerk_limits_deg_s3", "notes", "xacro_args",
    )
    urdf = s.file_path("urdf")
    xacro_args = _xacro_args(s, urdf)
    pkg = s.raw("package_dirs", required=False, default=[])
    if not isinstance(pkg, list) or not all(isinstance(x, str) for x in pkg):
        raise s.err("package_dirs", "expected a list of folder names")
    package_dirs = []
    for d in pkg:
        p = (s.file.parent / d).resolve()
        if not p.is_dir():
            raise s.err("package_dirs", f"folder not found: {d}")
        package_dirs.append(p)
    base = s.pose("base", required=False) or pin.SE3.Identity()
    joints = s.string_list("joints", required=False)
    locked = s.raw("locked_deg", required=False, default={})
    if not isinstance(locked, dict) or not all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in locked.values()
    ):
        raise s.err("locked_deg", "expected a mapping joint name → angle in degrees")
    home = s.vector("home_deg", None)
    vel = s.vector("velocity_limits_deg_s", None, required=False, positive=True)
    acc = s.vector("acceleration_limits_deg_s2", None, required=False, positive=True)
    jerk = s.vector("jerk_limits_deg_s3", None, required=False, positive=True)
    return RobotSpec(
        urdf=urdf,
        package_dirs=package_dirs,
        base=base,
        flange=s.string("flange"),
        joints=joints,
        locked_rad={k: float(np.radians(v)) for k, v in locked.items()},
        home_rad=np.radians(home),
        velocity_rad_s=None if vel is None else np.radians(vel),
        acceleration_rad_s2=None if acc is None else np.radians(acc),
        jerk_rad_s3=None if jerk is None else np.radians(jerk),
        xacro_args=xacro_args,
    )


def _xacro_args(s: _Section, urdf: Path) -> dict[str, str]:
    """``robot.xacro_args``: a mapping arg name → value (number, text or boolean; passed as text)."""
    raw = s.raw("xacro_args", required=False, default={})
    if not isinstance(raw, dict) or not all(
        isinstance(k, str) and isinstance(v, str | int | float | bool) for k, v in raw.items()
    ):
        raise s.err("xacro_args", "expected a mapping xacro arg name → value")
    if raw and urdf.suffix.lower() != ".xacro":
        raise s.err("xacro_args", f"robot.urdf {urdf.name} is not a .xacro file; xacro_args apply to xacro only")
    return {k: (str(v).lower() if isinstance(v, bool) else str(v)) for k, v in raw.items()}


def _mesh(s: _Section, units: str) -> MeshRef | None:
    f = s.file_path("mesh", required=False)
    return None if f is None else MeshRef(f, units)


def _units(s: _Section) -> str:
    return s.string("mesh_units", required=False, default="mm", choices=("mm", "m"))


def _workpiece(s: _Section, holds: str) -> WorkpieceSpec:
    s.allow("mesh", "mesh_units", "mount", "pose")
    units = _units(s)
    mesh = _mesh(s, units)
    if holds == "workpiece":
        if s.has("pose"):
            raise s.err("pose", "the robot holds the workpiece: give 'mount' (flange frame), not 'pose'")
        return WorkpieceSpec(mesh, mount=s.pose("mount"))
    if s.has("mount"):
        raise s.err("mount", "the robot holds the tool: give the workpiece 'pose' (world), not 'mount'")
    return WorkpieceSpec(mesh, pose=s.pose("pose"))


def _tool(tools: _Section, name: str, holds: str) -> ToolSpec:
    s = tools.section(name)
    ttype = s.string("type", choices=tuple(TOOL_JOINTS))
    common = ["type", "pose", "mount", "joints_deg", "feed_angle_deg", "tilt_deg", "tilt_tolerance_deg",
              "mesh", "mesh_units", "virtual_inertia", "notes"]
    extra = {
        "torus": ["R_mm", "r_mm"],
        "cylinder": ["r_mm", "length_mm"],
        "axisymmetric": ["standoff_mm", "radius_mm", "length_mm"],
        "point": ["radius_mm", "length_mm"],
    }[ttype]
    s.allow(*common, *extra)
    params: dict[str, float] = {}
    if ttype == "torus":
        R = s.number("R_mm", lo=0, lo_open=True)
        r = s.number("r_mm", lo=0, lo_open=True)
        if r >= R:
            raise s.err("r_mm", f"a torus needs r < R (got r = {r:g} mm, R = {R:g} mm)")
        params = {"R": R * 1e-3, "r": r * 1e-3}
    elif ttype == "cylinder":
        params = {
            "r": s.number("r_mm", lo=0, lo_open=True) * 1e-3,
            "L": s.number("length_mm", lo=0, lo_open=True) * 1e-3,
        }
    else:
        params = {
            "radius": s.number("radius_mm", required=False, default=30.0, lo=0, lo_open=True) * 1e-3,
            "length": s.number("length_mm", required=False, default=80.0, lo=0, lo_open=True) * 1e-3,
        }
    ranges: dict[str, tuple[float, float]] = {}
    jd = s.section("joints_deg", required=ttype in ("torus", "cylinder"))
    names = TOOL_JOINTS[ttype]
    if ttype == "point":
        if jd is not None and jd.data:
            raise s.err("joints_deg", "a point tool has no virtual joints")
    else:
        jd = jd or _Section({}, s.file, s.key("joints_deg"))
        jd.allow(*([names[0], "gamma"] if ttype == "torus" else [names[0]]))
        if ttype == "axisymmetric":
            ranges["theta"] = jd.range_pair("theta", jd.raw("theta", False, [-180.0, 180.0]), np.pi / 180)
        else:
            ranges["phi"] = jd.range_pair("phi", jd.raw("phi"), np.pi / 180)
        if ttype == "torus":
            ranges["gamma"] = jd.range_pair("gamma", jd.raw("gamma"), np.pi / 180)
            if ranges["gamma"][0] <= -np.pi / 2 or ranges["gamma"][1] >= np.pi / 2:
                raise jd.err("gamma", "expected a range inside (-90, 90) degrees")
    if ttype == "cylinder":
        half = params["L"] / 2
        ranges["s"] = (-half, half)
    if ttype == "axisymmetric" and s.has("standoff_mm"):
        lo, hi = s.range_pair("standoff_mm", s.raw("standoff_mm"), 1e-3)
        if lo < 0:
            raise s.err("standoff_mm", "expected a stand-off range of non-negative distances")
        ranges["d"] = (lo, hi)
    pose = s.pose("pose", required=False)
    mount = s.pose("mount", required=False)
    if holds == "workpiece" and pose is None:
        raise s.err("pose", "the robot holds the workpiece: the tool needs its 'pose' in the world")
    if holds == "tool" and mount is None:
        raise s.err("mount", "the robot holds the tool: the tool needs its 'mount' in the flange frame")
    tilt_tol = s.number("tilt_tolerance_deg", required=False, default=0.0, lo=0.0, hi=45.0)
    return ToolSpec(
        name=name,
        type=ttype,
        params=params,
        joint_ranges=ranges,
        pose=pose if holds == "workpiece" else None,
        mount=mount if holds == "tool" else None,
        feed_angle=np.radians(s.number("feed_angle_deg", required=False, default=0.0)),
        tilt=np.radians(s.number("tilt_deg", required=False, default=0.0, lo=-89.0, hi=89.0)),
        tilt_tolerance=float(np.radians(tilt_tol)),
        mesh=_mesh(s, _units(s)),
        virtual_inertia=_virtual_inertia(s, names),
    )


def _virtual_inertia(s: _Section, names: tuple[str, ...]) -> float | dict[str, float]:
    """``virtual_inertia``: one positive number for every virtual joint, or a mapping joint → number."""
    if not isinstance(s.raw("virtual_inertia", required=False), dict):
        return s.number("virtual_inertia", required=False, default=1e-3, lo=0.0, lo_open=True)
    vi = s.section("virtual_inertia")
    assert vi is not None
    vi.allow(*names)
    return {j: vi.number(j, lo=0.0, lo_open=True) for j in names if vi.has(j)}


def _obstacles(top: _Section, file: Path) -> list[ObstacleSpec]:
    raw = top.raw("obstacles", required=False, default=[])
    if not isinstance(raw, list):
        raise InputError("expected a list of obstacles", file, "obstacles")
    out = []
    seen = set()
    for i, item in enumerate(raw):
        s = _Section(item, file, f"obstacles[{i}]")
        s.allow("name", "box_mm", "cylinder_mm", "sphere_mm", "mesh", "mesh_units", "pose")
        name = s.string("name")
        if name in seen:
            raise s.err("name", f"duplicate obstacle name {name!r}")
        seen.add(name)
        kinds = [k for k in ("box_mm", "cylinder_mm", "sphere_mm", "mesh") if s.has(k)]
        if len(kinds) != 1:
            raise s.err("name", "expected exactly one of box_mm, cylinder_mm, sphere_mm, mesh")
        pose = s.pose("pose")
        k = kinds[0]
        if k == "box_mm":
            out.append(ObstacleSpec(name, "box", pose, size=s.vector(k, 3, positive=True) * 1e-3))
        elif k == "cylinder_mm":
            out.append(ObstacleSpec(name, "cylinder", pose, size=s.vector(k, 2, positive=True) * 1e-3))
        elif k == "sphere_mm":
            out.append(ObstacleSpec(name, "sphere", pose, size=s.vector(k, 1, positive=True) * 1e-3))
        else:
            out.append(ObstacleSpec(name, "mesh", pose, mesh=_mesh(s, _units(s))))
    return out


def _process(s: _Section, tools: dict[str, ToolSpec]) -> ProcessSpec:
    s.allow("tool", "feed_speed_mm_s", "approach_mm")
    tool = s.string("tool")
    if tool not in tools:
        raise s.err("tool", f"unknown tool {tool!r}; the cell's tools are {sorted(tools)}")
    return ProcessSpec(
        tool,
        s.number("feed_speed_mm_s", lo=0, lo_open=True) * 1e-3,
        s.number("approach_mm", required=False, default=50.0, lo=0.0, hi=500.0) * 1e-3,
    )


def _optimize(s: _Section | None) -> OptimizeSpec:
    o = OptimizeSpec()
    if s is None:
        return o
    s.allow(
        "strategy", "objectives", "weights", "joint_limit_margin_deg", "clearance_min_mm",
        "clearance_influence_mm", "manipulability_min", "singularity", "max_joint_step_deg", "tolerance",
        "step_mm", "gain", "null_gain", "correction_null_steps", "max_iterations", "seeds", "allowed_contacts",
    )
    o.strategy = s.string(
        "strategy", required=False, default=o.strategy, choices=("most_critical", "weighted")
    )
    o.objectives = s.string_list("objectives", required=False, choices=OBJECTIVES) or o.objectives
    w = s.section("weights", required=False)
    if w is not None:
        w.allow(*OBJECTIVES)
        o.weights = {k: w.number(k, lo=0.0) for k in w.data}
    o.joint_limit_margin = np.radians(s.number("joint_limit_margin_deg", False, 10.0, lo=0, lo_open=True))
    o.clearance_min = s.number("clearance_min_mm", False, 5.0, lo=0.0) * 1e-3
    o.clearance_influence = s.number("clearance_influence_mm", False, 60.0, lo=0, lo_open=True) * 1e-3
    if o.clearance_influence <= o.clearance_min:
        raise s.err("clearance_influence_mm", "expected an influence distance larger than clearance_min_mm")
    o.manipulability_min = s.number("manipulability_min", False, 0.01, lo=0.0)
    sg = s.section("singularity", required=False)
    if sg is not None:
        sg.allow("wrist_only")
        o.singularity_wrist_only = sg.boolean("wrist_only", False)
    o.max_joint_step = np.radians(s.number("max_joint_step_deg", False, 5.0, lo=0, lo_open=True))
    tol = s.section("tolerance", required=False)
    if tol is not None:
        tol.allow("position_mm", "orientation_deg")
        o.tol_position = tol.number("position_mm", False, 0.1, lo=0, lo_open=True) * 1e-3
        o.tol_orientation = np.radians(tol.number("orientation_deg", False, 0.1, lo=0, lo_open=True))
    o.step = s.number("step_mm", False, 2.0, lo=0, lo_open=True) * 1e-3
    o.gain = s.number("gain", False, 1.0, lo=0, lo_open=True, hi=1.0)
    o.null_gain = s.number("null_gain", False, 1.0, lo=0.0)
    o.correction_null_steps = s.string("correction_null_steps", False, "all", choices=("all", "sub_steps"))
    o.max_iterations = s.integer("max_iterations", False, 60, lo=1)
    o.seeds = s.integer("seeds", False, 1, lo=1)
    ac = s.raw("allowed_contacts", required=False, default=[])
    if not isinstance(ac, list) or not all(
        isinstance(p, list) and len(p) == 2 and all(isinstance(x, str) for x in p) for p in ac
    ):
        raise s.err("allowed_contacts", "expected a list of [body, body] name pairs")
    o.allowed_contacts = [(a, b) for a, b in ac]
    return o


def _output(s: _Section | None) -> OutputSpec:
    o = OutputSpec()
    if s is None:
        return o
    s.allow("rate_hz", "formats", "rapid_max_lines", "krl_max_lines")
    o.rate_hz = s.number("rate_hz", False, 250.0, lo=1.0, hi=10000.0)
    fm = s.string_list("formats", required=False)
    if fm is not None:
        if not fm:
            raise s.err("formats", f"expected at least one format ({FORMATS_HINT})")
        o.formats = fm
    o.rapid_max_lines = s.integer("rapid_max_lines", False, 5000, lo=50)
    o.krl_max_lines = s.integer("krl_max_lines", False, 1400, lo=50)
    return o
