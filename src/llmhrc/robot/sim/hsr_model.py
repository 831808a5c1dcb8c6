"""Our HSR-B-like robot in MJCF, from the public HSR-B kinematics.

Joint layout and limits follow ``shared/reference/hsr_kinematics.md``: a planar
base (x, y, yaw), arm lift with the torso lift coupled at 0.5x, arm_flex,
arm_roll, wrist_flex, wrist_roll, head pan/tilt with an Xtion-like RGB-D camera
and a parallel gripper. Collision bits: robot geoms are contype 2 and collide
with furniture (1) and objects (4) but not with the floor or themselves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from llmhrc.core.plan import GRIPPER_MAX_WIDTH

CAMERA_WIDTH = 640
CAMERA_HEIGHT = 480
CAMERA_HFOV_DEG = 58.0
CAMERA_FY = (CAMERA_WIDTH / 2.0) / np.tan(np.radians(CAMERA_HFOV_DEG / 2.0))
CAMERA_FOVY_DEG = float(np.degrees(2.0 * np.arctan((CAMERA_HEIGHT / 2.0) / CAMERA_FY)))
# the HSR-B's head stereo pair (hsrb_description): 0.14 m apart, 0.99483 x 0.75049 rad field of view,
# 2 cm ahead of and 6.1 cm above the tilt axis; the person's eyes in VR
STEREO_OFFSET = (0.02, 0.07, 0.061)  # the left camera's position on the head's tilt link (the right: -y)
STEREO_FOVY_DEG = float(np.degrees(0.75049))
STEREO_CAMERAS = ("head_l_stereo", "head_r_stereo")

FINGER_MAX = GRIPPER_MAX_WIDTH / 2  # each finger's travel from the centre
GRASP_SITE_DEPTH = 0.055  # grasp site ahead of the palm, along the approach axis
FINGERTIP_DEPTH = 0.08
BASE_RADIUS = 0.215


@dataclass(frozen=True)
class JointSpec:
    name: str
    lower: float
    upper: float
    velocity: float  # rad/s or m/s
    kp: float
    kv: float


# The joints the whole-body IK moves, in order (base x, y, yaw, then the arm).
IK_JOINTS: tuple[str, ...] = (
    "base_x",
    "base_y",
    "base_yaw",
    "arm_lift",
    "arm_flex",
    "arm_roll",
    "wrist_flex",
    "wrist_roll",
)

JOINTS: dict[str, JointSpec] = {
    j.name: j
    for j in (
        JointSpec("base_x", -3.0, 3.0, 0.3, 30000.0, 3000.0),
        JointSpec("base_y", -3.0, 3.0, 0.3, 30000.0, 3000.0),
        JointSpec("base_yaw", -np.pi, np.pi, 1.0, 6000.0, 600.0),
        JointSpec("arm_lift", 0.0, 0.69, 0.2, 20000.0, 1500.0),
        JointSpec("torso_lift", 0.0, 0.345, 0.1, 8000.0, 500.0),
        JointSpec("arm_flex", -2.62, 0.0, 1.2, 2500.0, 120.0),
        JointSpec("arm_roll", -2.09, 3.84, 2.0, 800.0, 40.0),
        JointSpec("wrist_flex", -1.92, 1.22, 1.5, 600.0, 25.0),
        JointSpec("wrist_roll", -1.92, 3.67, 1.5, 600.0, 25.0),
        JointSpec("head_pan", -3.84, 1.75, 1.0, 60.0, 6.0),
        JointSpec("head_tilt", -1.57, 0.52, 1.0, 60.0, 6.0),
    )
}

# home ("init") arm posture: arm up, hand pointing forward below the camera's view
HOME = {"arm_lift": 0.05, "arm_flex": 0.0, "arm_roll": 0.0, "wrist_flex": -np.pi / 2, "wrist_roll": 0.0}

ROBOT_GEOM_GROUP = 1  # robot geoms are in their own group, so rays can skip them
ROBOT_CLASS_DEFAULTS = """
    <default class="robot">
      <geom contype="2" conaffinity="5" group="1" rgba="0.92 0.92 0.94 1" friction="1 0.01 0.001"/>
      <joint armature="0.05" damping="1"/>
      <default class="robot_dark"><geom rgba="0.15 0.15 0.17 1"/></default>
      <default class="finger">
        <geom type="box" condim="6" friction="1.5 0.02 0.002" solref="0.005 1"
              solimp="0.95 0.99 0.001" rgba="0.2 0.2 0.22 1"/>
        <joint type="slide" range="0 0.065" armature="0.01" damping="0.5"/>
      </default>
    </default>
"""


def _joint(name: str, kind: str, axis: str, extra: str = "") -> str:
    j = JOINTS[name]
    limited = "" if name == "base_yaw" else f' range="{j.lower} {j.upper}"'
    return f'<joint name="{name}" type="{kind}" axis="{axis}"{limited} {extra}/>'


def robot_body_xml(*, ik_only: bool = False, base_x_max: float = 3.0) -> str:
    """The robot's ``<body>`` tree at the origin (its base joints are its world pose).

    ``ik_only`` leaves out the head and fingers.
    """
    gc = ' gravcomp="1"'
    sx, sy, sz = STEREO_OFFSET
    fingers = (
        ""
        if ik_only
        else f"""
                  <body name="hand_l_finger"{gc}>
                    <joint name="hand_l_finger" class="finger" axis="0 1 0"/>
                    <inertial pos="0 0.01 0.045" mass="0.06" diaginertia="2e-5 2e-5 2e-5"/>
                    <geom name="hand_l_finger" class="finger" size="0.012 0.006 0.035" pos="0 0.006 0.045"/>
                  </body>
                  <body name="hand_r_finger"{gc}>
                    <joint name="hand_r_finger" class="finger" axis="0 -1 0"/>
                    <inertial pos="0 -0.01 0.045" mass="0.06" diaginertia="2e-5 2e-5 2e-5"/>
                    <geom name="hand_r_finger" class="finger" size="0.012 0.006 0.035" pos="0 -0.006 0.045"/>
                  </body>"""
    )
    head = (
        ""
        if ik_only
        else f"""
      <body name="torso_lift_link" pos="0 0 0.752"{gc}>
        {_joint("torso_lift", "slide", "0 0 1")}
        <inertial pos="0 0 -0.1" mass="3" diaginertia="0.05 0.05 0.02"/>
        <geom class="robot_dark" type="cylinder" size="0.05 0.12" pos="-0.03 0 -0.12"/>
        <body name="head_pan_link"{gc}>
          {_joint("head_pan", "hinge", "0 0 1")}
          <inertial pos="0 0 0.05" mass="0.5" diaginertia="0.002 0.002 0.002"/>
          <body name="head_tilt_link" pos="0.02 0 0"{gc}>
            {_joint("head_tilt", "hinge", "0 -1 0")}
            <inertial pos="0 0 0.15" mass="1" diaginertia="0.005 0.005 0.005"/>
            <geom class="robot" type="box" size="0.06 0.11 0.07" pos="-0.155 0 0.17"/>
            <geom class="robot_dark" type="box" size="0.01 0.09 0.02" pos="-0.088 0 0.2152"/>
            <camera name="head_rgbd" pos="-0.0798 0.022 0.2152" xyaxes="0 -1 0 0 0 1"
                    fovy="{CAMERA_FOVY_DEG:.4f}"/>
            <camera name="{STEREO_CAMERAS[0]}" pos="{sx} {sy} {sz}" xyaxes="0 -1 0 0 0 1"
                    fovy="{STEREO_FOVY_DEG:.4f}"/>
            <camera name="{STEREO_CAMERAS[1]}" pos="{sx} {-sy} {sz}" xyaxes="0 -1 0 0 0 1"
                    fovy="{STEREO_FOVY_DEG:.4f}"/>
          </body>
        </body>
      </body>"""
    )
    palm_geoms = (
        ""
        if ik_only
        else """
                  <geom class="robot_dark" type="box" size="0.03 0.045 0.012" pos="0 0 -0.002"/>
                  <geom class="robot" type="box" size="0.03 0.04 0.05" pos="0 0 -0.064"/>"""
    )
    return f"""
    <body name="base_link" pos="0 0 0"{gc} childclass="robot">
      <joint name="base_x" type="slide" axis="1 0 0" range="{JOINTS["base_x"].lower} {base_x_max}"/>
      <joint name="base_y" type="slide" axis="0 1 0" range="{JOINTS["base_y"].lower} {JOINTS["base_y"].upper}"/>
      <joint name="base_yaw" type="hinge" axis="0 0 1" limited="false"/>
      <inertial pos="0 0 0.15" mass="40" diaginertia="1.5 1.5 1.2"/>
      <geom type="cylinder" size="{BASE_RADIUS} 0.15" pos="0 0 0.16"/>
      <geom class="robot_dark" type="cylinder" size="{BASE_RADIUS + 0.003} 0.012" pos="0 0 0.31"/>
      <body name="arm_lift_link" pos="0 0 0.340"{gc}>
        {_joint("arm_lift", "slide", "0 0 1")}
        <inertial pos="0.05 0 -0.05" mass="3" diaginertia="0.03 0.03 0.01"/>
        <geom class="robot" type="box" size="0.07 0.08 0.06" pos="0.07 0.04 0"/>
        <body name="arm_flex_link" pos="0.141 0.078 0"{gc}>
          {_joint("arm_flex", "hinge", "0 -1 0")}
          <inertial pos="0 0 0.17" mass="1.5" diaginertia="0.015 0.015 0.002"/>
          <geom class="robot" type="capsule" size="0.032" fromto="0 0 0.03 0.005 0 0.33"/>
          <body name="arm_roll_link" pos="0.005 0 0.345"{gc}>
            {_joint("arm_roll", "hinge", "0 0 1")}
            <inertial pos="0 0 0" mass="0.5" diaginertia="0.001 0.001 0.001"/>
            <body name="wrist_flex_link"{gc}>
              {_joint("wrist_flex", "hinge", "0 -1 0")}
              <inertial pos="0 0 0.03" mass="0.4" diaginertia="0.001 0.001 0.001"/>
              <body name="wrist_roll_link"{gc}>
                {_joint("wrist_roll", "hinge", "0 0 1")}
                <inertial pos="0 0 0.06" mass="0.4" diaginertia="0.001 0.001 0.001"/>
                <body name="hand_palm_link" pos="0.012 0 0.1405" euler="0 0 3.14159265"{gc}>
                  <inertial pos="0 0 -0.03" mass="0.5" diaginertia="0.001 0.001 0.001"/>
                  {palm_geoms}
                  <site name="grasp_site" pos="0 0 {GRASP_SITE_DEPTH}" size="0.006" rgba="0 1 0 0"/>
                  {fingers}
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
      {head}
    </body>"""


def head_pan_tilt(origin: np.ndarray, base_yaw: float, target: np.ndarray) -> tuple[float, float]:
    """Head pan (relative to the base) and tilt (positive up) that look from ``origin`` at ``target``."""
    d = np.asarray(target, dtype=float) - np.asarray(origin, dtype=float)
    pan = float(np.arctan2(d[1], d[0]) - base_yaw)
    pan = (pan + np.pi) % (2 * np.pi) - np.pi
    return pan, float(np.arctan2(d[2], np.hypot(d[0], d[1])))


def robot_actuators_xml() -> str:
    """Position servos for every joint; one force-limited servo drives both fingers."""
    out = []
    for j in JOINTS.values():
        out.append(
            f'<position name="{j.name}" joint="{j.name}" kp="{j.kp}" kv="{j.kv}" '
            f'ctrlrange="{j.lower} {j.upper}"' + (' ctrllimited="false"' if j.name == "base_yaw" else "") + "/>"
        )
    out.append(
        '<position name="gripper" joint="hand_l_finger" kp="2000" kv="30" ctrlrange="0 0.065" forcerange="-25 25"/>'
    )
    return "\n    ".join(out)


def robot_equality_xml() -> str:
    return (
        '<joint name="finger_coupling" joint1="hand_r_finger" joint2="hand_l_finger" '
        'polycoef="0 1 0 0 0" solref="0.002 1"/>'
    )


def ik_model_xml(base_x_max: float) -> str:
    """A robot-only model for the whole-body IK: base and arm chain, no geoms that collide."""
    return f"""
<mujoco model="hsr_ik">
  <compiler angle="radian"/>
  <default>{ROBOT_CLASS_DEFAULTS}</default>
  <worldbody>{robot_body_xml(ik_only=True, base_x_max=base_x_max)}</worldbody>
</mujoco>"""
