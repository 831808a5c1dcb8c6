"""Whole-body differential IK with mink over base x, y, yaw, arm lift and the four arm joints."""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from llmhrc.core.geometry import Pose, rotation_angle
from llmhrc.robot.sim import hsr_model


@dataclass(frozen=True)
class IKSolution:
    q: np.ndarray  # joint values in hsr_model.IK_JOINTS order
    position_error: float  # metres
    orientation_error: float  # radians
    iterations: int

    def converged(self, pos_tol: float = 0.005, rot_tol: float = 0.05) -> bool:
        return self.position_error <= pos_tol and self.orientation_error <= rot_tol


class WholeBodyIK:
    """Solves grasp-site poses for the robot-only model; warm-started from a given q.

    Args:
        base_x_max: the furthest forward the base may go (keeps the column off the table).
        base_cost: posture weight keeping the base where it is; lower lets the base move more.
    """

    def __init__(self, base_x_max: float, base_cost: float = 0.05) -> None:
        self.model = mujoco.MjModel.from_xml_string(hsr_model.ik_model_xml(base_x_max))
        self.configuration = mink.Configuration(self.model)
        self.frame = mink.FrameTask("grasp_site", "site", position_cost=1.0, orientation_cost=0.5, lm_damping=1e-3)
        cost = np.array([base_cost, base_cost, base_cost * 0.5, 0.01, 0.01, 0.02, 0.01, 0.005])
        self.posture = mink.PostureTask(self.model, cost=cost)
        self.limits = [mink.ConfigurationLimit(self.model)]
        self._home = np.array([0, 0, 0, hsr_model.HOME["arm_lift"], -1.2, 0.0, -0.35, 0.0])

    def forward(self, q: np.ndarray) -> Pose:
        """Grasp-site pose for joint values ``q``."""
        self.configuration.update(np.asarray(q, dtype=float))
        t = self.configuration.get_transform_frame_to_world("grasp_site", "site")
        return Pose.from_matrix(t.translation(), t.rotation().as_matrix())

    def solve(
        self,
        target: Pose,
        q0: np.ndarray,
        *,
        base_target: np.ndarray | None = None,
        arm_posture: np.ndarray | None = None,
        max_iters: int = 60,
        pos_tol: float = 0.002,
        rot_tol: float = 0.02,
    ) -> IKSolution:
        """Iterate differential IK from ``q0`` towards ``target``.

        ``base_target`` (x, y, yaw) is where the posture task pulls the base; default: stay.
        ``arm_posture`` (the five arm joints) is where it pulls the arm; default: the home posture.
        """
        q0 = np.asarray(q0, dtype=float)
        lo, hi = self.model.jnt_range[:, 0], self.model.jnt_range[:, 1]
        limited = self.model.jnt_limited.astype(bool)
        q = q0.copy()
        q[limited] = np.clip(q[limited], lo[limited] + 1e-6, hi[limited] - 1e-6)
        self.configuration.update(q)
        posture_target = self._home.copy()
        posture_target[:3] = q0[:3] if base_target is None else base_target
        if arm_posture is not None:
            posture_target[3:] = arm_posture
        self.posture.set_target(posture_target)
        self.frame.set_target(mink.SE3.from_rotation_and_translation(mink.SO3.from_matrix(target.rotation), target.p))
        dt = 0.1
        it = 0
        pe = re = np.inf
        for it in range(1, max_iters + 1):  # noqa: B007 - the count is returned
            vel = mink.solve_ik(
                self.configuration, [self.frame, self.posture], dt, "daqp", damping=1e-4, limits=self.limits
            )
            self.configuration.integrate_inplace(vel, dt)
            pe, re = self._errors(target)
            if pe < pos_tol and re < rot_tol:
                break
        return IKSolution(self.configuration.q.copy(), pe, re, it)

    def _errors(self, target: Pose) -> tuple[float, float]:
        t = self.configuration.get_transform_frame_to_world("grasp_site", "site")
        pe = float(np.linalg.norm(t.translation() - target.p))
        re = rotation_angle(t.rotation().as_matrix(), target.rotation)
        return pe, re
