import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest

from llmhrc.robot.sim import kitchen
from llmhrc.robot.sim.robot import SimHSR
from llmhrc.robot.sim.truth import true_scene


@pytest.fixture
def robot_apple_cup():
    """A robot in a scene with an apple, a plate and two cups; closed after the test."""
    with SimHSR(kitchen.generate(3, required=("apple", "plate", "cup", "cup"))) as r:
        yield r, true_scene(r.world)
