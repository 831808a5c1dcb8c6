"""How our robot model maps onto a ROS 2 robot: topics, action servers, joint names, QoS, timeouts.

Read from ``[robot.ros2]`` of ``config.toml`` (``LLMHRC_ROS2_<KEY>`` in the environment overrides a
key). The defaults fit a Toyota HSR-B under ros2_control, as far as its public documentation goes;
``llmhrc sim ros2-bridge`` serves exactly these names. Example for another robot::

    [robot.ros2]
    namespace = "/my_robot"
    joint_states = "joint_states"
    arm_action = "arm_controller/follow_joint_trajectory"
    joints = { arm_lift = "torso_joint", arm_flex = "shoulder_joint" }
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, fields, replace
from typing import Any

from llmhrc.core.config import ConfigError, config_path, load_config

# our joint (robot.sim.hsr_model) -> the robot's joint, HSR-B names
HSR_JOINTS: dict[str, str] = {
    "base_x": "odom_x",
    "base_y": "odom_y",
    "base_yaw": "odom_t",
    "arm_lift": "arm_lift_joint",
    "arm_flex": "arm_flex_joint",
    "arm_roll": "arm_roll_joint",
    "wrist_flex": "wrist_flex_joint",
    "wrist_roll": "wrist_roll_joint",
    "head_pan": "head_pan_joint",
    "head_tilt": "head_tilt_joint",
    "gripper": "hand_motor_joint",
}
ARM = ("arm_lift", "arm_flex", "arm_roll", "wrist_flex", "wrist_roll")
BASE = ("base_x", "base_y", "base_yaw")
HEAD = ("head_pan", "head_tilt")


@dataclass(frozen=True)
class Ros2Mapping:
    """Names and settings of one ROS 2 robot (see the module for the file section).

    Attributes:
        namespace: prefixed to every relative name below.
        joint_states: ``sensor_msgs/JointState`` in.
        odom: ``nav_msgs/Odometry`` in: the base's pose in the world (the map) frame.
        rgb, depth, camera_info: the head camera (``sensor_msgs/Image`` rgb8/bgr8, depth 32FC1 in
            metres or 16UC1 in millimetres, registered to the colour image).
        stereo_left, stereo_right: the head's stereo pair (``sensor_msgs/Image``), what a person in VR
            sees; subscribed only while someone is in VR. Empty: the robot has none, and both eyes
            see the head camera.
        arm_action, head_action, base_action: ``control_msgs/action/FollowJointTrajectory`` servers.
        gripper_action: ``control_msgs/action/GripperCommand``; position is the finger gap in metres
            times ``gripper_scale``.
        joints: our joint name -> the robot's (``HSR_JOINTS`` keys); the base's are the odometry
            joints of an omni-base trajectory controller.
        gripper_scale: the robot's gripper position per metre of finger gap.
        grip_effort: GripperCommand max_effort (N) for ``close``; ``close_low`` uses ``grip_effort_low``.
        reliable: reliable QoS for the camera and states (best effort loses large frames over UDP).
        ready_timeout_s: wall seconds to wait for joint states, odometry and the action servers.
        stale_s: wall seconds without a joint state after which the robot counts as lost.
        goal_timeout_s: wall seconds an action server may take to accept or cancel a goal.
        speed: fraction of the joint velocity limits motions use.
        domain_id: the DDS domain (None: ``ROS_DOMAIN_ID``'s).
    """

    namespace: str = ""
    joint_states: str = "joint_states"
    odom: str = "odom"
    rgb: str = "head_rgbd_sensor/rgb/image_rect_color"
    depth: str = "head_rgbd_sensor/depth_registered/image_rect_raw"
    camera_info: str = "head_rgbd_sensor/rgb/camera_info"
    stereo_left: str = "head_l_stereo_camera/image_rect_color"
    stereo_right: str = "head_r_stereo_camera/image_rect_color"
    arm_action: str = "arm_trajectory_controller/follow_joint_trajectory"
    head_action: str = "head_trajectory_controller/follow_joint_trajectory"
    base_action: str = "omni_base_controller/follow_joint_trajectory"
    gripper_action: str = "gripper_controller/gripper_cmd"
    joints: dict[str, str] = field(default_factory=lambda: dict(HSR_JOINTS))
    gripper_scale: float = 1.0
    grip_effort: float = 25.0
    grip_effort_low: float = 8.0
    reliable: bool = True
    ready_timeout_s: float = 20.0
    stale_s: float = 1.0
    goal_timeout_s: float = 5.0  # a controller answers in milliseconds; a loaded machine can take seconds
    speed: float = 0.7
    domain_id: int | None = None

    def name(self, relative: str) -> str:
        """``relative`` under the namespace (an absolute name stays as it is)."""
        if relative.startswith("/"):
            return relative
        ns = self.namespace.strip("/")
        return f"/{ns}/{relative}" if ns else f"/{relative}"

    @property
    def has_stereo(self) -> bool:
        """It names a stereo pair (both topics)."""
        return bool(self.stereo_left and self.stereo_right)

    def joint(self, ours: str) -> str:
        return self.joints.get(ours, HSR_JOINTS[ours])

    @staticmethod
    def load(**overrides: Any) -> Ros2Mapping:
        """The mapping from ``[robot.ros2]`` and ``LLMHRC_ROS2_*``, then ``overrides``.

        Raises:
            ConfigError: an unknown key, a value of the wrong type or an unknown joint.
        """
        section = load_config().get("robot", {})
        table = section.get("ros2", {}) if isinstance(section, dict) else {}
        if not isinstance(table, dict):
            raise ConfigError(f"[robot.ros2] in {config_path()} must be a table")
        known = {f.name: f for f in fields(Ros2Mapping)}
        values: dict[str, Any] = {}
        for key, value in table.items():
            if key not in known:
                raise ConfigError(
                    f"[robot.ros2] {key} in {config_path()} is not a setting; use one of {', '.join(known)}"
                )
            values[key] = value
        for key in known:
            env = os.environ.get(f"LLMHRC_ROS2_{key.upper()}")
            if env and key != "joints":
                values[key] = env
        values.update({k: v for k, v in overrides.items() if v is not None})
        out = Ros2Mapping()
        typed: dict[str, Any] = {}
        for key, value in values.items():
            default = getattr(out, key)
            try:
                if isinstance(default, bool):
                    typed[key] = value if isinstance(value, bool) else str(value).lower() in ("1", "true", "yes")
                elif key == "domain_id":
                    typed[key] = None if value in (None, "") else int(value)
                    if typed[key] is not None and not 0 <= typed[key] <= 232:
                        raise ValueError("a DDS domain is 0 to 232")
                elif isinstance(default, float):
                    typed[key] = float(value)
                elif isinstance(default, dict):
                    if not isinstance(value, dict) or not all(isinstance(v, str) for v in value.values()):
                        raise TypeError("a table of joint names")
                    unknown = set(value) - set(HSR_JOINTS)
                    if unknown:
                        raise TypeError(f"unknown joints {sorted(unknown)}; ours are {', '.join(HSR_JOINTS)}")
                    typed[key] = {**HSR_JOINTS, **value}
                else:
                    typed[key] = str(value)
            except (TypeError, ValueError) as e:
                raise ConfigError(f"[robot.ros2] {key} = {value!r}: {e}") from None
        return replace(out, **typed)
