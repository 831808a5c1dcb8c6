"""The LLM planner (in progress): plans as typed objects, shown as the paper's Pythonic code."""

from llmhrc.planner.code import PlanParseError, normalise_code, parse_code, to_code

__all__ = ["PlanParseError", "normalise_code", "parse_code", "to_code"]
