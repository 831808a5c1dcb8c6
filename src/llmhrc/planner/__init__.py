"""The LLM planner: a command and a scene in, an understood goal (or a refusal or a question) and a validated,
feasibility-checked typed plan out."""

from llmhrc.planner.ambiguity import Clarification, resolve_references, with_choice
from llmhrc.planner.code import PlanParseError, normalise_code, parse_code, to_code
from llmhrc.planner.feasibility import Verdict, WorldState, check
from llmhrc.planner.planner import Planner, PlanResult
from llmhrc.planner.prompt import system_prompt
from llmhrc.planner.schema import plan_from_json, plan_schema, plan_to_json
from llmhrc.planner.search import Found, NoPlanError, search
from llmhrc.planner.understanding import Refusal, Understood
from llmhrc.planner.validate import PlanRejectedError, validate
from llmhrc.skills.naming import match_skill, name_skill

__all__ = [
    "Clarification",
    "Found",
    "NoPlanError",
    "PlanParseError",
    "PlanRejectedError",
    "PlanResult",
    "Planner",
    "Refusal",
    "Understood",
    "Verdict",
    "WorldState",
    "check",
    "match_skill",
    "name_skill",
    "normalise_code",
    "parse_code",
    "plan_from_json",
    "plan_schema",
    "plan_to_json",
    "resolve_references",
    "search",
    "system_prompt",
    "to_code",
    "validate",
    "with_choice",
]
