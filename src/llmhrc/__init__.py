"""llmhrc: LLM-driven robot manipulation with a human in the loop."""

import os

# headless rendering needs its OpenGL backend chosen before anything imports mujoco
os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
