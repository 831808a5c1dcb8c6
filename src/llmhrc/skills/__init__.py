"""The motion functions the planner may use: the basic library's signatures and descriptions."""

from llmhrc.skills.basic import BASIC_LIBRARY, Param, SkillSpec, bind

__all__ = ["BASIC_LIBRARY", "Param", "SkillSpec", "bind"]
