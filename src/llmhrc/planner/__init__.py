"""The LLM planner (in progress): plans as typed objects, shown as the paper's Pythonic code."""

from llmhrc.planner.code import PlanParseError, normalise_code, parse_code, to_code
from llmhrc.planner.prompt import system_prompt
from llmhrc.planner.schema import plan_from_json, plan_schema

__all__ = [
    "PlanParseError",
    "normalise_code",
    "parse_code",
    "plan_from_json",
    "plan_schema",
    "system_prompt",
    "to_code",
]
