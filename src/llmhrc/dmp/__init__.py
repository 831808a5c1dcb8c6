"""Dynamical movement primitives (numpy only): per-dimension discrete DMPs and a Cartesian pose DMP.

* :class:`DiscreteDMP` (:mod:`llmhrc.dmp.discrete`): Ijspeert et al. (2013) over d dimensions.
* :class:`CartesianDMP` (:mod:`llmhrc.dmp.cartesian`): position, unit quaternion (w, x, y, z) after
  Ude et al. (2014), and gripper width; rollouts are :class:`PoseTrajectory`; ``to_dict`` / ``from_dict``
  for storage.
* :func:`to_frame` / :func:`from_frame` (and ``pose_*`` for one pose): a trajectory relative to an
  object's frame and back, so a skill follows the object when it moves.
"""

from llmhrc.dmp.cartesian import (
    CartesianDMP,
    PoseTrajectory,
    from_frame,
    pose_from_frame,
    pose_to_frame,
    to_frame,
)
from llmhrc.dmp.discrete import METHODS, DiscreteDMP, DMPBase, Rollout

__all__ = [
    "METHODS",
    "CartesianDMP",
    "DMPBase",
    "DiscreteDMP",
    "PoseTrajectory",
    "Rollout",
    "from_frame",
    "pose_from_frame",
    "pose_to_frame",
    "to_frame",
]
