"""Generated cells for the robustness suite (``bench/bench_robustness.py``, issues 16 and 26).

Every case is a cell nobody tuned — **no** ``optimize:`` section, every optimiser key at its default —
with a **witness** when one was found: a motion that meets every waypoint rule, found by
``bench/witness.py`` without trajgen's solver. Case ``i`` is drawn from its own random stream
``numpy.random.default_rng([SEED, i])``, so one case can be regenerated alone and the first k cases
do not depend on how many are generated.

What is drawn, per case (``describe_design()`` prints the table):

* **kind**: even indices a roughing loop, odd ones a finishing raster (half and half).
* **robot** (cycled over the case pairs): the bundled PA-10 and ABB IRB 1600 (``cells/robots/``), and
  the UR5, UR10, Franka Panda, UFactory xArm 7 and Unitree Z1 of the ``example-robot-data`` package
  (a dev dependency; ``package://`` mesh URIs resolve with ``robot.package_dirs`` = the package's
  ``share`` folder). Locked joints: the Panda's fingers, the Z1's gripper. ``robot.srdf`` is the
  package's SRDF where it ships one for that URDF (the UR5's, the Panda's, the xArm's, the Z1's);
  the UR10, the PA-10 and the IRB 1600 use trajgen's automatic rule (``trajgen/model/selfcollision.py``).
* **workpiece**: one of the three parametric lasts of ``cad_samples/`` at a size drawn around its own
  (graded with ``trajgen.cad.grading``, mesh and path).
* **roughing**: the last's sample loop (``trajgen path roughing``), the robot holding the last 60 mm
  out of its flange at a random turn about the flange axis, against a torus grinding disc (R 100,
  r 20 mm) with its motor housing and hood (the machine of ``cells/pa10_roughing.yaml``), the wheel
  axis horizontal, the hood's open side towards the robot.
* **rasters** (``trajgen path raster``), by the case pair, one of :data:`RASTER_VARIANTS`: a round
  cream brush (axisymmetric, free roll θ) on a spindle in front of its housing, a felt roller
  (cylinder, φ and s) cantilevered from its motor, or a spray nozzle (axisymmetric, θ and a stand-off
  d in 80–150 mm) in front of a cabin wall — each fixed in the world with the robot holding the last —
  or a rotary brush (torus, R 50, r 25 mm) on the robot's flange over a last standing on a fixture
  post (``robot_holds: tool``); over the toe, the vamp, the quarters or the whole upper.
* **placement**: azimuth (±60°), distance (a band of the robot's reach) and height are drawn; a
  placement is kept when a multi-start damped-least-squares IK on the job's own contact task brings
  the first waypoint to the tool within all joint limits and 5 mm clear of everything in the job's
  python-fcl scene, and reaches the waypoints at 1/3 and 2/3 of the path (limits only).
* **home**: 2000 configurations within the joint limits, ranked by how near the flange is to the
  contact configuration's flange pulled 150 mm back along the surface normal (and its rotation); the
  first collision-free one with 20 mm to spare is the home.
* **witness** (``witness=True``): a placement must first have a clear IK configuration at every 25th
  waypoint (:func:`pointwise_clear`, a cheap necessary condition); then ``bench/witness.py`` searches
  it; when it finds none,
  another placement is drawn, up to :data:`WITNESS_TRIES` times; the last placement is then kept
  unwitnessed (it still runs, outside the suite's denominator). The witness is written beside the
  cell (``witness.npz``) and its figures into the case's row.

The cell files use absolute paths for the URDF and the package folder and a relative one for the
graded mesh (``last.stl`` beside the cell), so a case folder can be re-run with ``trajgen run``.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import asdict, dataclass, field
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

import numpy as np
import pinocchio as pin
import trimesh
import yaml

ROOT = Path(__file__).resolve().parent.parent

SEED = 26  # issue 26
N_CASES = 60
ROBOT_ORDER = ["pa10", "abb_irb1600", "ur5", "ur10", "panda", "xarm7", "z1"]
LASTS = {"reference_last": 42, "court_last": 38, "boot_last": 43}  # model → size of its sample (EU)
SIZE_SPAN = 3  # sizes drawn in [size - 3, size + 3] (EU)
#: (tool, region) of the rasters, by the case pair; the tool decides who holds what
RASTER_VARIANTS = [("brush", "toe"), ("roller", "quarter"), ("spray", "toe"), ("flange_brush", "vamp"),
                   ("brush", "quarter"), ("roller", "toe"), ("spray", "quarter"), ("flange_brush", "upper")]
#: region → (pass spacing, step) mm
RASTERS = {"toe": (6.0, 3.0), "quarter": (10.0, 3.0), "vamp": (8.0, 3.0), "upper": (12.0, 4.0)}
#: the tools whose feed keeps the pass's sense (no free roll about the normal): trajgen path raster --feed pass
PASS_FEED = {"roller", "flange_brush"}
MOUNT_MM = 60.0
CLEAR_CONTACT = 0.005  # m: the first contact configuration is this clear of everything
CLEAR_HOME = 0.020  # m: the home is this clear of everything
HOME_SAMPLES = 2000
PLACEMENT_TRIES = 40
WITNESS_TRIES = 3
IK_STARTS = 24
ERD = "example-robot-data"


@dataclass(frozen=True)
class RobotModel:
    """A robot as a generated cell uses it (limits None: the URDF's, defaults as trajgen's)."""

    name: str
    urdf: Path
    flange: str
    reach: float  # m: rough reach from the shoulder, for the placement band
    shoulder_z: float  # m: height of the shoulder over the base
    base_z: float = 0.0  # m: the robot's base on a pedestal this high (0: on the floor)
    package_dirs: tuple[Path, ...] = ()
    joints: tuple[str, ...] | None = None
    locked_deg: tuple[tuple[str, float], ...] = ()
    velocity_deg_s: tuple[float, ...] | None = None
    acceleration_deg_s2: tuple[float, ...] | None = None
    jerk_deg_s3: tuple[float, ...] | None = None
    srdf: Path | None = None  # robot.srdf of the cell (None: trajgen's automatic rule)


def erd_share() -> Path | None:
    """The ``share`` folder of the example-robot-data package (the ``package://`` root), or None."""
    try:
        d = Path(distribution(ERD).locate_file("cmeel.prefix/share"))
    except PackageNotFoundError:
        return None
    return d if (d / ERD / "robots").is_dir() else None


@functools.lru_cache(maxsize=1)
def robot_models() -> dict[str, RobotModel]:
    """Every robot of the suite whose files are installed (the bundled two always)."""
    cells = ROOT / "cells"
    pa10 = yaml.safe_load((cells / "pa10_roughing.yaml").read_text())["robot"]
    abb = yaml.safe_load((cells / "abb_roughing.yaml").read_text())["robot"]

    def limits(r: dict) -> dict:
        return {
            "velocity_deg_s": tuple(r["velocity_limits_deg_s"]),
            "acceleration_deg_s2": tuple(r["acceleration_limits_deg_s2"]),
            "jerk_deg_s3": tuple(r["jerk_limits_deg_s3"]),
        }

    out = {
        "pa10": RobotModel("pa10", cells / "robots" / "pa10.urdf", "flange", 0.95, 0.317, **limits(pa10)),
        "abb_irb1600": RobotModel(
            "abb_irb1600", cells / "robots" / "abb_irb1600.urdf", "flange", 1.35, 0.486, **limits(abb)
        ),
    }
    share = erd_share()
    if share is not None:
        rb = share / ERD / "robots"
        ur = rb / "ur_description" / "urdf"
        out["ur5"] = RobotModel("ur5", ur / "ur5_robot.urdf", "tool0", 0.85, 0.089, 0.4, (share,),
                                srdf=rb / "ur_description" / "srdf" / "ur5.srdf")
        out["ur10"] = RobotModel("ur10", ur / "ur10_robot.urdf", "tool0", 1.25, 0.128, 0.2, (share,))
        out["panda"] = RobotModel(
            "panda", rb / "panda_description" / "urdf" / "panda.urdf", "panda_hand_tcp", 0.85, 0.333, 0.2, (share,),
            joints=tuple(f"panda_joint{i}" for i in range(1, 8)),
            locked_deg=(("panda_finger_joint1", 0.0), ("panda_finger_joint2", 0.0)),
            srdf=rb / "panda_description" / "srdf" / "panda.srdf",
        )
        out["xarm7"] = RobotModel("xarm7", rb / "xarm_description" / "urdf" / "xarm7.urdf", "link_eef", 0.7, 0.267,
                                  0.2, (share,), srdf=rb / "xarm_description" / "srdf" / "xarm7.srdf")
        out["z1"] = RobotModel(
            "z1", rb / "z1_description" / "urdf" / "z1.urdf", "gripperStator", 0.7, 0.1, 0.3, (share,),
            joints=tuple(f"joint{i}" for i in range(1, 7)), locked_deg=(("jointGripper", 0.0),),
            srdf=rb / "z1_description" / "srdf" / "z1.srdf",
        )
    return out


class NoPlacement(RuntimeError):
    """No placement in the robot's reach band reaches the case's path at all (the case is not drawn)."""


@dataclass(frozen=True)
class Design:
    """What case ``index`` draws from, before any random draw."""

    robot: str
    kind: str  # roughing | raster
    last: str
    tool: str  # disc | brush | roller | spray | flange_brush
    region: str  # raster region, or "loop"

    @property
    def holds(self) -> str:
        return "tool" if self.tool == "flange_brush" else "workpiece"


def case_design(index: int) -> Design:
    """Case ``index``'s design: even indices roughing, odd rasters; robots cycle over the case pairs,
    lasts rotate per robot, raster variants cycle with the pairs."""
    kind = "roughing" if index % 2 == 0 else "raster"
    k = index // 2
    robot = ROBOT_ORDER[k % len(ROBOT_ORDER)]
    lasts = list(LASTS)
    last = lasts[(k + k // len(ROBOT_ORDER)) % len(lasts)]
    if kind == "roughing":
        return Design(robot, kind, last, "disc", "loop")
    tool, region = RASTER_VARIANTS[k % len(RASTER_VARIANTS)]
    return Design(robot, kind, last, tool, region)


def describe_design(count: int = N_CASES) -> str:
    """A text table of what each case index draws (robot, path kind, last, tool, region)."""
    lines = ["case  robot        kind      last            tool          region  holds"]
    for i in range(count):
        d = case_design(i)
        lines.append(f"{i:4d}  {d.robot:12s} {d.kind:9s} {d.last:15s} {d.tool:13s} {d.region:7s} {d.holds}")
    return "\n".join(lines)


@dataclass
class Case:
    """One generated case (lengths mm, angles deg, as in the cell file)."""

    index: int
    robot: str
    last: str
    size: float
    kind: str  # roughing | raster
    region: str  # raster region, or "loop"
    tool: str  # the cell's tool name
    tool_type: str
    holds: str  # robot_holds
    placed_xyz_mm: list[float]  # the fixed tool's (workpiece mode) or the fixed last's (tool mode) position
    placed_rpy_deg: list[float]
    mount_yaw_deg: float
    home_deg: list[float]
    contact_deg: list[float]  # the IK configuration at waypoint 0 (robot joints, then virtual)
    home_clearance_mm: float
    placement_tries: int
    waypoints: int
    cell: str  # file, relative to the output folder
    path: str
    witness: dict = field(default_factory=dict)  # the witness search's row ({} when not searched)

    @property
    def witnessed(self) -> bool:
        return bool(self.witness.get("found"))

    def row(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------------------
# workpieces and paths
# ---------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _last_mesh(last: str) -> trimesh.Trimesh:
    return trimesh.load(str(ROOT / "cad_samples" / last / "last.stl"), force="mesh")


@functools.lru_cache(maxsize=32)
def _base_path(last: str, kind: str, region: str, feed: str):
    """The path of the last at its own size: the sample roughing loop, or a raster of ``region``."""
    from trajgen.cad.raster import raster_path
    from trajgen.inputs.pathfile import read_path

    if kind == "roughing":
        return read_path(ROOT / "cad_samples" / last / "roughing.csv")
    spacing, step = RASTERS[region]
    return raster_path(_last_mesh(last), region, spacing, step, None, None, feed=feed)


def _write_workpiece(folder: Path, d: Design, size: float) -> tuple[Path, Path, int, trimesh.Trimesh]:
    """Graded mesh (last.stl) and path (path.csv) of the case into ``folder``."""
    from trajgen.cad.grading import grade_mesh, grade_path
    from trajgen.fileio import atomic_write_bytes
    from trajgen.inputs.pathfile import write_path

    base = LASTS[d.last]
    mesh = grade_mesh(_last_mesh(d.last), base, size)
    mesh_file = folder / "last.stl"
    atomic_write_bytes(mesh_file, mesh.export(file_type="stl"))
    feed = "pass" if d.tool in PASS_FEED else "travel"
    path = grade_path(_base_path(d.last, d.kind, d.region, feed), base, size)
    path_file = folder / "path.csv"
    write_path(path_file, path, {"robustness_case": folder.name})
    return mesh_file, path_file, len(path), mesh


# ---------------------------------------------------------------------------------------
# cell YAML
# ---------------------------------------------------------------------------------------


def _rpy_deg(R: np.ndarray) -> list[float]:
    return [round(float(math.degrees(a)), 6) for a in pin.rpy.matrixToRpy(R)]


def _pose(T: pin.SE3) -> dict:
    return {"xyz": [round(float(v) * 1e3, 4) for v in T.translation], "rpy_deg": _rpy_deg(T.rotation)}


def _se3(xyz_mm, rpy_deg) -> pin.SE3:
    from trajgen.model.geometry import pose_se3

    return pose_se3(np.asarray(xyz_mm, dtype=float) * 1e-3, np.radians(np.asarray(rpy_deg, dtype=float)))


# each fixed tool's machine in the tool's frame: name → (kind, size, centre) in mm (box: full edges;
# cylinder: radius, length along z)
_MACHINES: dict[str, dict[str, tuple[str, list[float], list[float]]]] = {
    # the grinding machine of cells/pa10_roughing.yaml (x away from the robot, y = the wheel axis)
    "disc": {"machine_housing": ("box", [320, 360, 150], [0, 60, -225]),
             "wheel_hood_top": ("box", [150, 90, 12], [75, 0, 136]),
             "wheel_hood_back": ("box", [12, 90, 260], [136, 0, 6])},
    # the cream brush (z = its face's normal, towards the robot; body z in [-80, 0] mm) on a 120 mm
    # spindle in front of its motor housing
    "brush": {"brush_housing": ("box", [250, 300, 200], [0, -50, -300]),
              "brush_spindle": ("cylinder", [15, 120], [0, 0, -140])},
    # the felt roller (axis = y, 220 mm long, r 60) on the shaft of its motor housing beyond its +y end
    "roller": {"roller_motor": ("box", [260, 300, 260], [0, 280, 0]),
               "roller_shaft": ("box", [40, 60, 40], [0, 140, 0])},
    # the spray nozzle (z = the spray axis) on its gun, in front of the cabin's back wall
    "spray": {"spray_gun": ("box", [60, 60, 160], [0, 0, -140]),
              "spray_cabin_wall": ("box", [700, 700, 40], [0, 0, -420])},
}
_FLOOR = {"name": "floor", "box_mm": [4000, 4000, 20], "pose": {"xyz": [0, 0, -20], "rpy_deg": [0, 0, 0]}}


def _tool_spec(tool: str) -> tuple[str, dict]:
    """(type, the tool section without its pose/mount)."""
    if tool == "disc":
        return "torus", {"type": "torus", "R_mm": 100, "r_mm": 20, "joints_deg": {"phi": [-85, 60], "gamma": [-45, 45]}}
    if tool == "brush":
        return "axisymmetric", {"type": "axisymmetric", "radius_mm": 40, "length_mm": 80,
                                "joints_deg": {"theta": [-720, 720]}}
    if tool == "roller":
        return "cylinder", {"type": "cylinder", "r_mm": 60, "length_mm": 220, "joints_deg": {"phi": [-270, 90]}}
    if tool == "spray":
        return "axisymmetric", {"type": "axisymmetric", "radius_mm": 20, "length_mm": 60, "standoff_mm": [80, 150],
                                "joints_deg": {"theta": [-720, 720]}, "virtual_inertia": 0.05}
    if tool == "flange_brush":
        return "torus", {"type": "torus", "R_mm": 50, "r_mm": 25, "joints_deg": {"phi": [-60, 60], "gamma": [-50, 50]},
                         "mount": {"xyz": [0, 0, 100], "rpy_deg": [0, 30, 0]}, "virtual_inertia": 0.5}
    raise ValueError(tool)


def _pedestal(model: RobotModel) -> list[dict]:
    """The column under a robot whose base is raised (its top 10 mm under the base)."""
    if model.base_z <= 0.0:
        return []
    h = model.base_z * 1e3 - 10.0
    return [{"name": "pedestal", "box_mm": [220, 220, round(h, 3)],
             "pose": {"xyz": [0, 0, round(h / 2, 3)], "rpy_deg": [0, 0, 0]}}]


def _machine(tool: str, T: pin.SE3) -> list[dict]:
    out = []
    for name, (kind, size, centre) in _MACHINES.get(tool, {}).items():
        P = T * pin.SE3(np.eye(3), np.asarray(centre, dtype=float) * 1e-3)
        out.append({"name": name, f"{kind}_mm": size, "pose": _pose(P)})
    return out


def _fixture(T_last: pin.SE3, mesh: trimesh.Trimesh) -> list[dict]:
    """The post and plate a standing last rests above (10 mm under its sole's lowest point there)."""
    lo, hi = mesh.bounds
    lo, hi = lo * 1e-3, hi * 1e-3  # the mesh file is in mm
    sole = float((T_last.rotation @ np.array([0.0, 0.0, lo[2]]) + T_last.translation)[2]) * 1e3
    centre = T_last * np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2]])
    top = sole - 10.0
    cx, cy = round(float(centre[0]) * 1e3, 3), round(float(centre[1]) * 1e3, 3)
    return [{"name": "fixture_post", "box_mm": [50, 50, round(top - 40.0, 3)],
             "pose": {"xyz": [cx, cy, round(40.0 + (top - 40.0) / 2, 3)], "rpy_deg": [0, 0, 0]}},
            {"name": "fixture_plate", "box_mm": [300, 300, 40], "pose": {"xyz": [cx, cy, 20.0], "rpy_deg": [0, 0, 0]}}]


def cell_dict(model: RobotModel, case_name: str, d: Design, xyz: list[float], rpy: list[float],
              mount_yaw: float, home_deg: list[float], mesh: trimesh.Trimesh) -> dict:
    """The cell file's content (no ``optimize`` section: every optimiser key at its default)."""
    robot: dict = {"urdf": str(model.urdf)}
    if model.package_dirs:
        robot["package_dirs"] = [str(p) for p in model.package_dirs]
    robot["base"] = {"xyz": [0, 0, round(model.base_z * 1e3, 3)], "rpy_deg": [0, 0, 0]}
    robot["flange"] = model.flange
    if model.srdf is not None and model.srdf.is_file():
        robot["srdf"] = str(model.srdf)
    if model.joints is not None:
        robot["joints"] = list(model.joints)
    if model.locked_deg:
        robot["locked_deg"] = dict(model.locked_deg)
    robot["home_deg"] = [round(float(v), 4) for v in home_deg]
    if model.velocity_deg_s is not None:
        robot["velocity_limits_deg_s"] = list(model.velocity_deg_s)
    if model.acceleration_deg_s2 is not None:
        robot["acceleration_limits_deg_s2"] = list(model.acceleration_deg_s2)
    if model.jerk_deg_s3 is not None:
        robot["jerk_limits_deg_s3"] = list(model.jerk_deg_s3)
    name = "brush" if d.tool == "flange_brush" else d.tool
    _, tool = _tool_spec(d.tool)
    pose = {"xyz": [round(v, 4) for v in xyz], "rpy_deg": [round(v, 4) for v in rpy]}
    T = _se3(xyz, rpy)
    if d.holds == "workpiece":
        tool = {**tool, "pose": pose}
        workpiece = {"mesh": "last.stl", "mesh_units": "mm",
                     "mount": {"xyz": [0, 0, MOUNT_MM], "rpy_deg": [180, 0, round(mount_yaw, 4)]}}
        obstacles = _machine(d.tool, T)
    else:
        workpiece = {"mesh": "last.stl", "mesh_units": "mm", "pose": pose}
        obstacles = _fixture(T, mesh)
    return {
        "name": case_name,
        "robot": robot,
        "robot_holds": d.holds,
        "workpiece": workpiece,
        "tools": {name: tool},
        "obstacles": [*obstacles, *_pedestal(model), _FLOOR],
        "process": {"tool": name, "feed_speed_mm_s": 40},
        "output": {"rate_hz": 250, "formats": ["csv"]},
    }


def _write_cell(file: Path, data: dict) -> None:
    from trajgen.fileio import atomic_write_text

    atomic_write_text(file, yaml.safe_dump(data, sort_keys=False))


# ---------------------------------------------------------------------------------------
# reach and home
# ---------------------------------------------------------------------------------------


@dataclass
class _Model:
    """What the generator needs of a cell: robot, tool, task, scene (no home check)."""

    robot: object
    tool: object
    task: object
    scene: object
    poses: list


def _model(cell_file: Path, path_file: Path) -> _Model:
    """The job's own objects for a cell (``trajgen.inputs.build``), without the home's collision check."""
    from trajgen.inputs.build import build_scene, build_tool, path_poses
    from trajgen.inputs.cell import load_cell
    from trajgen.inputs.pathfile import read_path
    from trajgen.model.contact import ContactTask
    from trajgen.model.robot import load_robot

    cell = load_cell(cell_file)
    rs = cell.robot
    robot = load_robot(rs.urdf, rs.flange, rs.base, home_rad=rs.home_rad, joints=rs.joints,
                       locked_rad=rs.locked_rad, package_dirs=rs.package_dirs, velocity=rs.velocity_rad_s,
                       acceleration=rs.acceleration_rad_s2, jerk=rs.jerk_rad_s3, source=cell.file)
    spec = cell.tools[cell.process.tool]
    tool = build_tool(spec)
    if cell.robot_holds == "workpiece":
        task = ContactTask(robot, tool, "workpiece", cell.workpiece.mount, spec.pose, spec.feed_angle, spec.tilt)
    else:
        task = ContactTask(robot, tool, "tool", spec.mount, cell.workpiece.pose, spec.feed_angle, spec.tilt)
    scene = build_scene(cell, spec, tool, robot, cell.optimize)
    return _Model(robot, tool, task, scene, path_poses(read_path(path_file)))


def _sample_box(robot) -> tuple[np.ndarray, np.ndarray]:
    """Sampling range of the robot joints: the limits, revolute ranges clipped to ±180°."""
    lo = np.maximum(robot.lower, -math.pi)
    hi = np.minimum(robot.upper, math.pi)
    return lo, hi


def solve_ik(m: _Model, P: pin.SE3, q0: np.ndarray, iterations: int = 150) -> tuple[np.ndarray, bool]:
    """Damped least squares on the contact task from ``q0`` (robot + virtual joints), clipped to the limits.

    Returns (q, converged): converged when the task error is under 0.05 mm and 0.05°.
    """
    lo = np.concatenate([m.robot.lower, m.tool.lower])
    hi = np.concatenate([m.robot.upper, m.tool.upper])
    q = np.clip(q0.astype(float).copy(), lo, hi)
    lam2 = 1e-4
    for _ in range(iterations):
        ev = m.task.evaluate(q, P)
        if ev.position_error < 5e-5 and ev.orientation_error < math.radians(0.05):
            return q, True
        J, e = ev.jacobian, ev.error
        dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), e)
        big = float(np.max(np.abs(dq)))
        if big > 0.2:
            dq *= 0.2 / big
        q = np.clip(q + dq, lo, hi)
    ev = m.task.evaluate(q, P)
    return q, bool(ev.position_error < 5e-5 and ev.orientation_error < math.radians(0.05))


def clear_of_everything(m: _Model, qr: np.ndarray, margin: float) -> bool:
    """No colliding pair (exact geometry); every checked pair at least ``CLEAR_CONTACT`` apart, and
    every pair with a body that is not a robot link (the held last, the tool, the machines) at
    least ``margin`` (m) apart. (Two links of a compact wrist, the UR's, are 14 mm apart in every
    configuration: links among themselves are held to the 5 mm only.)"""
    sc = m.scene
    if sc is None:
        return True
    for pd in sc.distances(qr, within=max(margin, CLEAR_CONTACT)):
        both_links = sc.body_kind(pd.a) == "link" and sc.body_kind(pd.b) == "link"
        if pd.distance < (CLEAR_CONTACT if both_links else margin):
            return False
    return not sc.in_collision(qr)


def _reach(m: _Model, rng: np.random.Generator) -> np.ndarray | None:
    """An IK configuration at waypoint 0, clear of everything; also the waypoints at 1/3 and 2/3 reached."""
    lo, hi = _sample_box(m.robot)
    n = m.robot.n
    q_first = None
    for _ in range(IK_STARTS):
        q0 = np.concatenate([rng.uniform(lo, hi), m.tool.neutral()])
        q, ok = solve_ik(m, m.poses[0], q0)
        if ok and clear_of_everything(m, q[:n], CLEAR_CONTACT):
            q_first = q
            break
    if q_first is None:
        return None
    N = len(m.poses)
    for k in (N // 3, (2 * N) // 3):
        reached = False
        for start in [q_first] + [np.concatenate([rng.uniform(lo, hi), m.tool.neutral()]) for _ in range(8)]:
            _, ok = solve_ik(m, m.poses[k], start, iterations=200)
            if ok:
                reached = True
                break
        if not reached:
            return None
    return q_first


#: the pre-filter before the witness search: every this many waypoints a clear IK configuration
POINTWISE_EVERY = 25


def pointwise_clear(m: _Model, q_first: np.ndarray, rng: np.random.Generator) -> bool:
    """Cheap necessary condition for a witness, before the witness search is spent on a placement: at
    every :data:`POINTWISE_EVERY`-th waypoint (and the last) an IK configuration within the limits and
    5 mm clear of everything (from the last one found, then from 4 random ones)."""
    lo, hi = _sample_box(m.robot)
    n, N = m.robot.n, len(m.poses)
    prev = q_first
    for k in [*range(POINTWISE_EVERY, N, POINTWISE_EVERY), N - 1]:
        for start in [prev] + [np.concatenate([rng.uniform(lo, hi), m.tool.neutral()]) for _ in range(4)]:
            q, ok = solve_ik(m, m.poses[k], start, iterations=120)
            if ok and clear_of_everything(m, q[:n], CLEAR_CONTACT):
                prev = q
                break
        else:
            return False
    return True


def _retreat(m: _Model, q_contact: np.ndarray) -> np.ndarray:
    """The direction (world) the flange backs off the contact along: the tool's outward normal when the
    robot holds the last (the last retracts from the tool), the last's outward normal when it holds the tool."""
    n = m.robot.n
    V = m.tool.surface_frame(q_contact[n:])
    if m.task.robot_holds == "workpiece":
        return (m.task.fixed_pose * V).rotation[:, 2]
    return -(m.task.fixed_pose * m.poses[0]).rotation[:, 2]


def _draw_home(m: _Model, q_contact: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, float] | None:
    """A collision-free home within the limits that roughly faces the contact (see the module doc)."""
    robot = m.robot
    n = robot.n
    lo, hi = _sample_box(robot)
    F0 = robot.flange_pose(q_contact[:n])
    target = F0.translation + 0.15 * _retreat(m, q_contact)
    samples = rng.uniform(lo, hi, size=(HOME_SAMPLES, n))
    scores = np.empty(len(samples))
    for k, q in enumerate(samples):
        F = robot.flange_pose(q)
        ang = np.linalg.norm(pin.log3(F0.rotation.T @ F.rotation))
        scores[k] = np.linalg.norm(F.translation - target) + 0.1 * ang
    for k in np.argsort(scores, kind="stable")[:400]:
        q = samples[k]
        if clear_of_everything(m, q, CLEAR_HOME):
            pd = m.scene.min_distance(q) if m.scene is not None else None
            return q, (float(pd.distance) if pd is not None else math.inf)
    return None


def _draw_placement(model: RobotModel, d: Design, rng: np.random.Generator) -> tuple[list[float], list[float]]:
    """Position (mm) and rpy (deg) of what stands fixed in the world — the tool, or the standing last —
    in the robot's reach band (before the IK check)."""
    az = rng.uniform(-60.0, 60.0)
    a = math.radians(az)
    r = rng.uniform(0.5, 0.85) * model.reach
    shoulder = model.base_z + model.shoulder_z
    if d.tool == "disc":
        z = max(shoulder + rng.uniform(-0.3, 0.15) * model.reach, 0.25)
        rpy = [0.0, 0.0, az + rng.uniform(-20.0, 20.0)]
    elif d.tool == "brush":
        z = max(shoulder + rng.uniform(-0.2, 0.3) * model.reach, 0.35)
        beta = rng.uniform(0.0, 40.0)
        rpy = [90.0 - beta, 0.0, az - 90.0]  # the face (z) towards the robot, tilted up by beta
    elif d.tool == "roller":
        z = max(shoulder + rng.uniform(-0.25, 0.25) * model.reach, 0.35)
        rpy = [0.0, 0.0, az + rng.uniform(-20.0, 20.0)]  # the axis (y) across the radial line, x away from the robot
    elif d.tool == "spray":
        z = max(shoulder + rng.uniform(-0.1, 0.35) * model.reach, 0.35)
        beta = rng.uniform(0.0, 50.0)
        rpy = [90.0 + beta, 0.0, az - 90.0]  # the spray axis (z) towards the robot, tilted down by beta
    else:  # flange_brush: the last stands on its post, sole down, at a random turn
        r = rng.uniform(0.45, 0.75) * model.reach
        z = max(shoulder + rng.uniform(-0.35, 0.05) * model.reach, 0.3)
        rpy = [0.0, 0.0, rng.uniform(-180.0, 180.0)]
    xyz = [round(r * math.cos(a) * 1e3, 1), round(r * math.sin(a) * 1e3, 1), round(z * 1e3, 1)]
    return xyz, [round(v, 3) for v in rpy]


# ---------------------------------------------------------------------------------------
# the cases
# ---------------------------------------------------------------------------------------


def alternates(index: int) -> list[Design]:
    """Designs to draw instead when case ``index``'s own has no reachable placement at all (a small arm
    and a long last): the same robot and kind with the other lasts, then (rasters) the next variants."""
    d = case_design(index)
    out = [Design(d.robot, d.kind, last, d.tool, d.region) for last in LASTS if last != d.last]
    if d.kind == "raster":
        k = RASTER_VARIANTS.index((d.tool, d.region))
        out = [Design(d.robot, d.kind, d.last, *RASTER_VARIANTS[(k + j) % len(RASTER_VARIANTS)])
               for j in range(1, 4)] + out
    return out


def generate_case(index: int, out_dir: Path, seed: int = SEED, witness: bool = False,
                  witness_budget: int | None = None) -> Case:
    """Draw case ``index`` and write its folder ``out_dir/case_NN`` (cell.yaml, path.csv, last.stl and,
    with ``witness``, witness.npz when the witness search finds one). When its design has no reachable
    placement at all, the :func:`alternates` are drawn in turn (the case's row says which)."""
    models = robot_models()
    d = case_design(index)
    if d.robot not in models:
        raise RuntimeError(f"robot {d.robot} needs the {ERD} package (pip install '.[dev]')")
    rng = np.random.default_rng([seed, index])
    folder = Path(out_dir) / f"case_{index:02d}"
    folder.mkdir(parents=True, exist_ok=True)
    for k, design in enumerate([d, *alternates(index)]):
        try:
            case = _draw(index, design, models[d.robot], rng, folder, Path(out_dir), seed, witness, witness_budget)
        except NoPlacement:
            continue
        if k:
            case.witness = {**case.witness, "design": f"drawn as {design.tool} {design.region} on {design.last}: "
                            f"{d.tool} {d.region} on {d.last} had no reachable placement"}
        return case
    raise NoPlacement(f"case {index} ({d.robot}, {d.kind}): no reachable placement in {PLACEMENT_TRIES} draws "
                      f"of its design or of {len(alternates(index))} alternates")


def _draw(index: int, d: Design, model: RobotModel, rng: np.random.Generator, folder: Path, out_dir: Path,
          seed: int, witness: bool, witness_budget: int | None) -> Case:
    """One design of case ``index`` drawn into ``folder`` (see :func:`generate_case`)."""
    size = float(LASTS[d.last] + int(rng.integers(-SIZE_SPAN, SIZE_SPAN + 1)))
    mount_yaw = float(round(rng.uniform(-180.0, 180.0), 3))
    _, path_file, waypoints, mesh = _write_workpiece(folder, d, size)
    cell_file = folder / "cell.yaml"
    name = f"robustness_{index:02d}_{d.robot}_{d.kind}"
    mid = [0.5 * (a + b) for a, b in zip(*_limits_deg(model), strict=True)]
    tool_type, _ = _tool_spec(d.tool)
    witness_tries = 0
    last: Case | None = None
    for tries in range(1, PLACEMENT_TRIES + 1):
        xyz, rpy = _draw_placement(model, d, rng)
        # a provisional home (mid-range: the model needs one within the limits; never checked)
        _write_cell(cell_file, cell_dict(model, name, d, xyz, rpy, mount_yaw, mid, mesh))
        m = _model(cell_file, path_file)
        q_contact = _reach(m, rng)
        if q_contact is None or (witness and not pointwise_clear(m, q_contact, rng)):
            continue
        home = _draw_home(m, q_contact, rng)
        if home is None:
            continue
        q_home, clearance = home
        home_deg = [round(float(v), 4) for v in np.degrees(q_home)]
        last_cell = cell_dict(model, name, d, xyz, rpy, mount_yaw, home_deg, mesh)
        _write_cell(cell_file, last_cell)
        last = Case(
            index=index, robot=d.robot, last=d.last, size=size, kind=d.kind, region=d.region,
            tool="brush" if d.tool == "flange_brush" else d.tool, tool_type=tool_type, holds=d.holds,
            placed_xyz_mm=xyz, placed_rpy_deg=rpy, mount_yaw_deg=mount_yaw, home_deg=home_deg,
            contact_deg=[round(float(v), 6) for v in np.degrees(q_contact)],
            home_clearance_mm=round(clearance * 1e3, 2), placement_tries=tries, waypoints=waypoints,
            cell=str(cell_file.relative_to(out_dir)), path=str(path_file.relative_to(out_dir)),
        )
        if not witness:
            return last
        from witness import witness_case

        kwargs = {} if witness_budget is None else {"max_solves": witness_budget}
        w, row = witness_case(cell_file, path_file, folder / "witness_scratch", [seed, index, 2, witness_tries],
                              **kwargs)
        witness_tries += 1
        row["tries"] = witness_tries
        last.witness = row
        target = folder / "witness.npz"
        if w is not None:
            w.save(target)
            row["file"] = str(target.relative_to(out_dir))
            return last
        target.unlink(missing_ok=True)
        if witness_tries >= WITNESS_TRIES:
            return last
    if last is not None:  # the folder holds the last placement tried (its provisional home): the case's again
        _write_cell(cell_file, last_cell)
        return last
    raise NoPlacement(f"case {index} ({d.robot}, {d.kind}, {d.tool}): no reachable placement in "
                      f"{PLACEMENT_TRIES} draws")


@functools.lru_cache(maxsize=8)
def _limits_deg(model: RobotModel) -> tuple[list[float], list[float]]:
    """The URDF's position limits (deg) of the robot's active joints."""
    full = pin.buildModelFromUrdf(str(model.urdf))
    names = list(model.joints) if model.joints else [
        full.names[i] for i in range(1, full.njoints) if full.joints[i].nq > 0
    ]
    idx = [full.joints[full.getJointId(j)].idx_q for j in names]
    return ([math.degrees(full.lowerPositionLimit[i]) for i in idx],
            [math.degrees(full.upperPositionLimit[i]) for i in idx])


def generate_cases(out_dir: Path, indices: list[int] | None = None, seed: int = SEED,
                   witness: bool = False) -> list[Case]:
    """Generate the cases ``indices`` (default: all ``N_CASES``) into ``out_dir``; writes cases.json."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    idx = list(range(N_CASES)) if indices is None else list(indices)
    cases = [generate_case(i, out_dir, seed, witness) for i in idx]
    write_manifest(out_dir, cases)
    return cases


def write_manifest(out_dir: Path, cases: list[Case]) -> None:
    """``out_dir/cases.json``: every case's row (what was drawn, where its files are)."""
    from trajgen.fileio import atomic_write_text

    atomic_write_text(Path(out_dir) / "cases.json", json.dumps([c.row() for c in cases], indent=1) + "\n")


def read_manifest(out_dir: Path) -> list[Case]:
    """The cases of a folder :func:`write_manifest` wrote (to run them again without drawing them again)."""
    rows = json.loads((Path(out_dir) / "cases.json").read_text())
    return [Case(**r) for r in rows]


if __name__ == "__main__":
    import sys
    import tempfile
    import time

    target = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(tempfile.mkdtemp(prefix="robustness_"))
    t0 = time.perf_counter()
    for c in generate_cases(target):
        print(f"{c.index:3d} {c.robot:12s} {c.kind:9s} {c.last:15s} {c.size:4.0f} {c.tool:7s} {c.region:7s} "
              f"placed {c.placed_xyz_mm} {c.placed_rpy_deg} tries {c.placement_tries} "
              f"home clear {c.home_clearance_mm} mm", flush=True)
    print(f"{target}: {time.perf_counter() - t0:.1f} s")
