"""Robot backends behind one protocol: ``robot.sim`` is the MuJoCo HSR."""

from llmhrc.robot.base import CameraFrame, Robot

__all__ = ["CameraFrame", "Robot"]
