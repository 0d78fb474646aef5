"""The contact task: frames F and T, the task error and the augmented Jacobian (DESIGN.md §2).

At a waypoint with pose P (workpiece_T_contact, from the path file), the workpiece
contact frame F must coincide with the tool target frame T = Tool · V(q_v) · C, where
C = Rz(feed_angle) · Ry(tilt) (process parameters).

* ``robot_holds: workpiece`` — F = base · flange(q_r) · mount · P, Tool fixed in the world;
* ``robot_holds: tool`` — F = wp_pose · P fixed, T = base · flange(q_r) · mount_tool · V · C.

Task error (6-vector in F's frame, linear first)::

    e(q) = log6(F⁻¹ T)

With body Jacobians J_F^b, J_T^b (6 × (n + n_v)) of F and T, the relative body twist of
M = F⁻¹T is J_T^b − Ad(M⁻¹) J_F^b, and ∂e/∂q = Jlog6(M) (J_T^b − Ad(M⁻¹) J_F^b).
The task Jacobian is J = −∂e/∂q: a step with J Δq = e removes the error to first
order. In ``workpiece`` mode it reads J = Jlog6(M) [Ad(M⁻¹) J_F  −Ad(C⁻¹) J_V], the
paper's J = [J_r  −J_v] (eq. 9) in F's frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .geometry import rot_y, rot_z
from .robot import Robot
from .tools.base import VirtualMechanism


@dataclass
class TaskEvaluation:
    """Error and Jacobian of the contact task at one configuration."""

    error: np.ndarray  # (6,) log6(F⁻¹T) in F
    jacobian: np.ndarray  # (6, n + n_v), J = −∂e/∂q
    F: pin.SE3  # world pose of the workpiece contact frame
    T: pin.SE3  # world pose of the tool target frame

    @property
    def position_error(self) -> float:
        """|p_T − p_F| (m)."""
        return math.dist(self.T.translation.tolist(), self.F.translation.tolist())

    @property
    def orientation_error(self) -> float:
        """Angle of R_Fᵀ R_T (rad)."""
        return math.hypot(*self.error[3:].tolist())


@dataclass(frozen=True)
class HeldTool:
    """The tool side of the contact task at fixed virtual joints (:meth:`ContactTask.held_tool`)."""

    VC: pin.SE3  # V(q_v) · C: the tool target frame in the tool frame
    JT_v: np.ndarray  # (6, n_v) Ad(C⁻¹) J_v: T's body Jacobian columns of the virtual joints


class ContactTask:
    """The contact between the workpiece path and the tool surface.

    Parameters
    ----------
    robot:
        The robot (its flange carries the workpiece or the tool).
    tool:
        The virtual mechanism of the process tool.
    robot_holds:
        ``"workpiece"`` or ``"tool"``.
    holder_mount:
        flange_T_workpiece (workpiece mode) or flange_T_tool (tool mode).
    fixed_pose:
        world_T_tool (workpiece mode) or world_T_workpiece (tool mode).
    feed_angle, tilt:
        Process angles (rad) of C = Rz(feed_angle) · Ry(tilt).
    """

    def __init__(
        self,
        robot: Robot,
        tool: VirtualMechanism,
        robot_holds: str,
        holder_mount: pin.SE3,
        fixed_pose: pin.SE3,
        feed_angle: float = 0.0,
        tilt: float = 0.0,
    ) -> None:
        if robot_holds not in ("workpiece", "tool"):
            raise ValueError(f"robot_holds must be 'workpiece' or 'tool', got {robot_holds!r}")
        self.robot = robot
        self.tool = tool
        self.robot_holds = robot_holds
        self.holder_mount = holder_mount
        self.fixed_pose = fixed_pose
        self.C = pin.SE3(rot_z(feed_angle) @ rot_y(tilt), np.zeros(3))
        self._Cinv_action = self.C.inverse().action
        self.n = robot.n
        self.nv = tool.n

    @property
    def dof(self) -> int:
        return self.n + self.nv

    def held_tool(self, qv: np.ndarray) -> HeldTool:
        """The tool side of the task at fixed virtual joints q_v, for :meth:`evaluate`'s ``held``.

        A solve that holds q_v (the corridor search's IK) evaluates the task many times at the
        same q_v: the tool's frame V(q_v)·C and its Jacobian columns are then computed once.
        """
        V, Jv = self.tool.frame_and_jacobian(qv)
        return HeldTool(V * self.C, self._Cinv_action @ Jv)

    def evaluate(self, q: np.ndarray, P: pin.SE3, held: HeldTool | None = None) -> TaskEvaluation:
        """Error and task Jacobian at q for the waypoint pose P (workpiece_T_contact, m).

        ``held`` (from :meth:`held_tool` at this q's q_v) reuses the tool side; the result is
        the same, bit for bit.
        """
        n, nv = self.n, self.nv
        qr, qv = q[:n], q[n:]
        JT = np.zeros((6, n + nv))
        JF = np.zeros((6, n + nv))
        if held is None:
            V, Jv = self.tool.frame_and_jacobian(qv)
            VC = V * self.C
            JT[:, n:] = self._Cinv_action @ Jv
        else:
            VC = held.VC
            JT[:, n:] = held.JT_v
        if self.robot_holds == "workpiece":
            X = self.holder_mount * P
            F, JF[:, :n] = self.robot.attached_frame_jacobian(qr, X)
            T = self.fixed_pose * VC
        else:
            Y = self.holder_mount * VC
            T, JT[:, :n] = self.robot.attached_frame_jacobian(qr, Y)
            F = self.fixed_pose * P
        M = F.actInv(T)
        e = pin.log6(M).vector
        Jlog = pin.Jlog6(M)
        J = Jlog @ (M.inverse().action @ JF - JT)
        return TaskEvaluation(e, J, F, T)

    def error(self, q: np.ndarray, P: pin.SE3) -> np.ndarray:
        """e(q) = log6(F⁻¹T) only (for finite-difference tests and checks)."""
        n = self.n
        qr, qv = q[:n], q[n:]
        T_tool = self.tool.surface_frame(qv) * self.C
        if self.robot_holds == "workpiece":
            F = self.robot.flange_pose(qr) * self.holder_mount * P
            T = self.fixed_pose * T_tool
        else:
            T = self.robot.flange_pose(qr) * self.holder_mount * T_tool
            F = self.fixed_pose * P
        return pin.log6(F.actInv(T)).vector
