"""Robot backends behind one protocol: ``robot.sim`` is the MuJoCo HSR."""

from llmhrc.robot.base import Robot

__all__ = ["Robot"]
