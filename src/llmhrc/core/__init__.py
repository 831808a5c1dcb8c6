"""Plain types shared by every layer: poses, scenes, motion calls, results, errors."""

from llmhrc.core.camera import CameraFrame
from llmhrc.core.errors import (
    InvalidArgumentError,
    LlmhrcError,
    RenderingUnavailableError,
    UnknownObjectError,
)
from llmhrc.core.geometry import Pose
from llmhrc.core.plan import MotionCall, Plan, SubTask
from llmhrc.core.results import Failure, MotionResult
from llmhrc.core.scene import Scene, SceneObject, TargetName

__all__ = [
    "CameraFrame",
    "Failure",
    "InvalidArgumentError",
    "LlmhrcError",
    "MotionCall",
    "MotionResult",
    "Plan",
    "Pose",
    "RenderingUnavailableError",
    "Scene",
    "SceneObject",
    "SubTask",
    "TargetName",
    "UnknownObjectError",
]
