"""The MuJoCo HSR in a randomised kitchen.

Headless rendering needs an OpenGL backend chosen before mujoco is imported:
``MUJOCO_GL=egl`` unless the user has set it.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")
