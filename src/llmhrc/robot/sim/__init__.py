"""The MuJoCo HSR in a randomised kitchen (``MUJOCO_GL`` defaults to egl: see ``llmhrc/__init__``)."""
