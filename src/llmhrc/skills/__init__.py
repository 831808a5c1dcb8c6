"""The motion functions the planner may use: the basic library and learned skills."""

from llmhrc.skills.basic import BASIC_LIBRARY, Param, SkillSpec, bind
from llmhrc.skills.learned import DMP_PUBLISH, LearnedSkill, library_with

__all__ = ["BASIC_LIBRARY", "DMP_PUBLISH", "LearnedSkill", "Param", "SkillSpec", "bind", "library_with"]
