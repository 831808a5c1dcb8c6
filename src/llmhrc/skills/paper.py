"""The paper's taught skills (Table II's HRC sub-tasks): what each one does, declared once for planning."""

from __future__ import annotations

from functools import cache
from importlib import resources
from pathlib import Path

from llmhrc.skills.learned import LearnedSkill, load_skill_declarations


def paper_skills_file() -> Path:
    """Declarations of the paper's taught skills (name, description, target, effects)."""
    return Path(str(resources.files("llmhrc.skills") / "data" / "paper_skills.json"))


@cache
def paper_skills() -> tuple[LearnedSkill, ...]:
    """The paper's taught skills, read once from :func:`paper_skills_file`."""
    return tuple(load_skill_declarations(paper_skills_file()))
