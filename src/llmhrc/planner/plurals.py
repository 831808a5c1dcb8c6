"""A plural names every object of its class: "put the bottles in the box" puts each bottle there.

A small model translating "put the cup and the bottles in the storage box" may name one of two
bottles. Where the command says a class in the plural and the understood goal puts some of its
objects somewhere but leaves others out, the others get the same fact, in the same stage.
"""

from __future__ import annotations

import re

from llmhrc.core import Scene
from llmhrc.core.catalog import NOUNS
from llmhrc.core.goals import Predicate, Stages
from llmhrc.core.scene import class_of_label

# facts several objects of a class can share (not holding or given: one hand; not stacked: on each other)
SHARED = frozenset({"inside", "on", "on_table", "beside"})


def said_in_plural(command: str, cls: str) -> bool:
    """Whether ``command`` says ``cls`` in the plural ("the bottles", "both mugs")."""
    text = command.lower()
    return any(re.search(rf"\b{re.escape(w)}(?:s|es)\b", text) for w in NOUNS.get(cls, (cls,)) if " " not in w)


def complete_plurals(command: str, stages: Stages, scene: Scene) -> Stages:
    """``stages`` with the objects a plural leaves out of them added (see the module docstring)."""
    named = {a for st in stages for p in st for a in p.args}
    out = [list(st) for st in stages]
    for cls in {o.cls for o in scene.objects}:
        members = [o.name for o in scene.of_class(cls)]
        missing = [m for m in members if m not in named]
        if len(members) < 2 or not missing or len(missing) == len(members) or not said_in_plural(command, cls):
            continue
        for k, st in enumerate(stages):
            model = next(
                (
                    p
                    for p in st
                    if p.name in SHARED
                    and class_of_label(p.args[0]) == cls
                    and all(class_of_label(a) != cls for a in p.args[1:])
                ),
                None,
            )
            if model is not None:
                out[k] += [Predicate(model.name, (m, *model.args[1:])) for m in missing]
                break
    return tuple(tuple(st) for st in out)
