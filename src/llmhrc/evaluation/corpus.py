"""A corpus of commands and their plans, for adapting and measuring the on-board planner.

Commands for the paper's task families and their compositions (put, stack, open,
close, power on, warm up, roast, clean the table, left/middle/right references,
learned skills by name) in many phrasings — phrasing templates with verb and
object synonyms — over randomised scenes. Each target is the skill calls
(``skills.templates``) and their expansion into motion calls, and it passes the
feasibility checker against its goal. The split is by phrasing template *and* by
scene seed, so a held-out score measures generalisation, not recall.
"""

from __future__ import annotations

import json
import random
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from llmhrc.core import Scene
from llmhrc.core.catalog import NOUNS, Kind, kind_of_label
from llmhrc.core.goals import Predicate, final_goal
from llmhrc.planner.ambiguity import resolve_references
from llmhrc.planner.feasibility import check
from llmhrc.planner.schema import plan_to_json
from llmhrc.planner.search import NoPlanError, search
from llmhrc.robot.sim.tasks import instance
from llmhrc.skills.learned import LearnedSkill
from llmhrc.skills.templates import TEMPLATES, SkillCall, clean_targets, expand

P = Predicate

# phrasing templates per family; {o} object, {d} destination, {a} appliance
PHRASES: dict[str, tuple[str, ...]] = {
    "put": (
        "put the {o} on the {d}", "place the {o} onto the {d}", "move the {o} to the {d}",
        "set the {o} down on the {d}", "pick up the {o} and put it on the {d}", "can you put the {o} on the {d}",
        "take the {o} and place it on the {d}", "I want the {o} on the {d}",
        "put the {o} onto the {d}", "transfer the {o} to the {d}", "place the {o} on top of the {d}",
        "lay the {o} on the {d}", "get the {o} onto the {d}", "carry the {o} over to the {d}",
    ),
    "put_in": (
        "put the {o} in the {d}", "place the {o} into the {d}", "drop the {o} into the {d}",
        "put the {o} away in the {d}", "store the {o} in the {d}", "move the {o} into the {d}",
        "pick up the {o} and put it in the {d}", "please put the {o} inside the {d}",
        "stash the {o} in the {d}", "load the {o} into the {d}", "place the {o} in the {d}",
        "drop the {o} in the {d}", "put the {o} into the {d}", "stick the {o} inside the {d}",
    ),
    "stack": (
        "stack {o} on {d}", "put {o} on top of {d}", "place {o} on {d}", "stack {o} onto {d}",
        "set {o} on top of {d}", "pile {o} on {d}",
        "put {o} onto {d}", "stack {o} on top of {d}", "rest {o} on {d}",
    ),
    "open": (
        "open the {a}", "open the {a} door", "please open the {a}", "pull the {a} door open",
        "can you open the {a}", "open up the {a}", "get the {a} open",
        "open the {a} for me", "swing the {a} door open", "open the door of the {a}", "pull open the {a}",
        "get the {a} door open", "open the {a} please",
    ),
    "close": (
        "close the {a}", "shut the {a}", "close the {a} door", "please shut the {a} door", "push the {a} door closed",
        "can you close the {a}",
        "close the {a} for me", "close up the {a}", "close the door of the {a}", "push the {a} shut",
        "get the {a} closed", "shut the {a} please",
    ),
    "power_on": (
        "power on the {a}", "turn on the {a}", "switch on the {a}", "start the {a}", "turn the {a} on",
        "switch the {a} on",
        "start up the {a}", "power up the {a}", "run the {a}", "turn the {a} knob on", "get the {a} running",
        "switch on the {a} for me",
    ),
    "warm_up": (
        "warm up the {o}", "heat the {o}", "heat the {o} in the microwave", "warm the {o} using the microwave",
        "microwave the {o}", "make the {o} warm",
        "reheat the {o}", "warm the {o} up", "heat up the {o}", "warm up the {o} in the microwave",
        "make the {o} hot", "heat the {o} up in the microwave",
    ),
    "roast": (
        "roast the {o}", "roast the {o} in the oven", "bake the {o}", "bake the {o} in the oven",
        "cook the {o} in the oven",
        "cook the {o}", "roast the {o} for me", "put the {o} in the oven and roast it", "bake the {o} for me",
        "cook the {o} in the oven for me", "roast the {o} using the oven",
    ),
    "clean": (
        "clean the table", "clear the table", "tidy up the table", "put everything on the table into the {d}",
        "clean up the table", "put all the cups and bottles in the {d}",
        "clean off the table", "clear off the table", "clear everything off the table into the {d}",
        "put everything from the table into the {d}", "empty the table into the {d}", "clear the table for me",
    ),
    "pick": (
        "pick up the {o}", "grab the {o} and hold it", "lift the {o} up", "hold the {o}", "pick the {o} up",
        "take the {o} in your hand", "lift up the {o} and keep holding it", "grab the {o}", "hold on to the {o}",
        "take hold of the {o}", "grasp the {o}", "pick the {o} up and hold it", "get the {o} in your hand",
        "hold the {o} in your hand", "grab hold of the {o}",
    ),
    "hand_over": (
        "hand me the {o}", "give me the {o}", "pass me the {o}", "bring me the {o}", "hand the {o} to me",
        "can you give me the {o}", "I need the {o}, hand it over", "pass the {o} over to me", "give the {o} to me",
        "hand over the {o}", "bring the {o} to me", "I'd like the {o}, please", "could you pass me the {o}",
        "give me the {o}, please", "bring the {o} over to me",
    ),
    "take_out": (
        "take the {o} out of the {s}", "remove the {o} from the {s}", "get the {o} out of the {s}",
        "take the {o} out", "pull the {o} out of the {s}", "move the {o} from the {s} to the table",
        "take the {o} out of the {s} and put it on the table", "get the {o} back out of the {s}",
        "empty the {o} out of the {s}",
        "take out the {o} from the {s}", "lift the {o} out of the {s}", "remove the {o} from inside the {s}",
        "pull out the {o} from the {s}", "bring the {o} out of the {s}", "get the {o} out from the {s}",
    ),
    "switch_off": (
        "switch off the {a}", "turn off the {a}", "turn the {a} off", "power off the {a}", "shut off the {a}",
        "stop the {a}", "switch the {a} off", "power down the {a}", "turn the {a} knob off",
        "turn off the {a} for me", "shut down the {a}", "switch off the {a} please", "turn the {a} off now",
        "power the {a} off", "stop the {a} running",
    ),
    "put_down": (
        "put the {o} down on the table", "set the {o} on the table", "place the {o} on the table",
        "put the {o} back on the table", "leave the {o} on the table", "move the {o} onto the table",
        "put the {o} down", "set the {o} down on the table", "return the {o} to the table",
        "put down the {o}", "place the {o} back on the table", "set down the {o}", "lower the {o} onto the table",
        "put the {o} down on the table again", "place the {o} down",
    ),
    "put_beside": (
        "put the {o} next to the {d}", "place the {o} beside the {d}", "set the {o} down next to the {d}",
        "move the {o} beside the {d}", "put the {o} by the {d}", "place the {o} alongside the {d}",
        "put the {o} on the table next to the {d}", "set the {o} beside the {d}", "move the {o} next to the {d}",
        "put the {o} near the {d}", "place the {o} next to the {d}", "set the {o} by the {d}",
        "move the {o} over next to the {d}", "put the {o} down beside the {d}", "stand the {o} next to the {d}",
    ),
    "put_many": (
        "put the {o} and the {o2} in the {d}", "place the {o} and the {o2} into the {d}",
        "put both the {o} and the {o2} in the {d}", "store the {o} and the {o2} in the {d}",
        "move the {o} and the {o2} into the {d}", "drop the {o} and the {o2} into the {d}",
        "put both the {o} and the {o2} into the {d}", "place the {o} and also the {o2} in the {d}",
        "put the {o} in the {d} and the {o2} too", "load the {o} and the {o2} into the {d}",
        "stash the {o} and the {o2} in the {d}", "move both the {o} and the {o2} into the {d}",
    ),
    # the scene's two cups, one on the other (the paper's Put&Stack); {n} a plural noun for cups
    "stack_all": (
        "stack the {n}", "stack the two {n}", "put one cup on top of the other", "stack both {n}",
        "pile up the {n}", "put the {n} on top of each other", "stack the {n} on each other",
        "make a stack of the two {n}", "stack up the {n}",
    ),
    # one command, several stages in a fixed order: {o} object, {a} appliance
    "in_and_close": (
        "put the {o} in the {a} and close the door", "put the {o} into the {a} and shut it",
        "put the {o} in the {a} and shut the door", "place the {o} inside the {a} and close it",
        "put the {o} in the {a}, then close the door", "put the {o} in the {a} and close the {a}",
        "put the {o} into the {a} and close the door", "place the {o} in the {a}, then shut it",
        "put the {o} in the {a} and then close it", "load the {o} into the {a} and shut the door",
        "put the {o} inside the {a} and shut it", "place the {o} into the {a} and close the {a} door",
    ),
    "open_and_put": (
        "open the {a} and put the {o} inside", "open the {a} door and put the {o} in",
        "open the {a}, then put the {o} in it", "open up the {a} and place the {o} inside",
        "first open the {a}, then put the {o} into it", "open the {a} and put the {o} in there",
        "open the {a}, then place the {o} inside", "open the {a} and then put the {o} in it",
        "open the {a} door, then put the {o} inside", "first open the {a} and then put the {o} in",
        "open the {a} and load the {o} into it", "open up the {a}, then put the {o} inside it",
    ),
    "out_and_close": (
        "take the {o} out of the {a} and close the door", "get the {o} out of the {a} and shut it",
        "remove the {o} from the {a} and close the {a}", "take the {o} out of the {a}, then shut the door",
        "take out the {o} from the {a} and close it", "pull the {o} out of the {a} and shut the door",
        "remove the {o} from the {a} and shut the door", "take the {o} out of the {a} and close it",
        "get the {o} out of the {a}, then close the door", "lift the {o} out of the {a} and shut it",
        "take out the {o} from the {a}, then close the {a}", "pull the {o} out of the {a} and close the door",
    ),
}  # fmt: skip
JOINERS = (
    "{a}, then {b}", "{a} and then {b}", "first {a}, then {b}", "{a} and {b}", "{a}. After that, {b}",
    "{a}, after that {b}", "{a}; then {b}", "{a}, and afterwards {b}", "{a}. Then {b}",
)  # fmt: skip
# the stages each multi-stage family asks for, in order; and the facts its scene starts with
STAGED = {
    "in_and_close": (lambda o, a: [[P("inside", (o, a))], [P("door_closed", (a,))]], lambda o, a: []),
    "open_and_put": (lambda o, a: [[P("door_open", (a,))], [P("inside", (o, a))]], lambda o, a: []),
    "out_and_close": (
        lambda o, a: [[P("on_table", (o,))], [P("door_closed", (a,))]],
        lambda o, a: [P("inside", (o, a))],
    ),
}
# a whole command said politely or with a filler; {c} the command
WRAPS = (
    "please {c}", "{c}, please", "{c} for me", "could you {c}", "can you {c} for me", "would you {c}",
    "I'd like you to {c}", "now {c}", "please {c} for me", "{c} now", "will you {c}", "I need you to {c}",
)  # fmt: skip
WRAP_P = 0.25
POSITIONS = {1: ("left", "leftmost", "first"), 2: ("second",), -1: ("right", "rightmost", "last")}
HELDOUT_EVERY = 3  # every third phrasing template of a family (and joiner) is held out
TRAIN_SEEDS = range(1000, 100_000)
HELDOUT_SEEDS = range(200_000, 300_000)


@dataclass
class Example:
    """One command with its target.

    ``command`` is what a person says; ``resolved`` what the model sees after code
    resolved position words to labels; ``skills`` the skill calls; ``plan`` their
    expansion (the plan schema's JSON); ``goal`` what must hold after it.
    """

    command: str
    resolved: str
    seed: int
    task: str
    family: str
    template: str
    skills: list[str]
    plan: dict
    goal: list[str]
    learned: bool = False
    split: str = "train"
    stages: list[list[str]] = field(default_factory=list)
    start: list[str] = field(default_factory=list)
    objects: list[str] = field(default_factory=list)  # the scene's labels, in its order (what a prompt lists)

    def to_json(self, with_plan: bool = True) -> str:
        d = asdict(self)
        if not with_plan:
            d.pop("plan")
        return json.dumps(d)


def _say(name: str, scene: Scene, rng: random.Random) -> str:
    """A spoken reference to ``name``: a class noun (with a synonym) for unique objects, else the label."""
    o = scene.get(name)
    if len(scene.of_class(o.cls)) > 1:
        return name
    return rng.choice(NOUNS.get(o.cls, (o.cls.replace("_", " "),)))


def _positional(name: str, scene: Scene, rng: random.Random) -> str | None:
    """'the left cup' for cup1 of several, when a position word names it; None otherwise."""
    o = scene.get(name)
    same = sorted(x.name for x in scene.of_class(o.cls))
    if len(same) < 2:
        return None
    k = same.index(name) + 1
    words = [*POSITIONS.get(k, ()), *(POSITIONS[-1] if k == len(same) else ())]
    if len(same) == 3 and k == 2:
        words.append("middle")
    return f"the {rng.choice(words)} {rng.choice(NOUNS[o.cls])}" if words else None


def _phrase(family: str, rng: random.Random, heldout: bool) -> tuple[str, str]:
    """(template id, template text) of ``family`` from the train or held-out part."""
    options = [(i, p) for i, p in enumerate(PHRASES[family]) if (i % HELDOUT_EVERY == HELDOUT_EVERY - 1) == heldout]
    i, p = rng.choice(options)
    return f"{family}/{i}", p


@dataclass(frozen=True)
class _Part:
    """One family's command in a scene: its template id and text, skill calls, stages and start facts."""

    tid: str
    text: str
    calls: list[SkillCall]
    stages: list[list[Predicate]]
    start: list[Predicate] = field(default_factory=list)


def _said(text: str, slot: str, name: str, scene: Scene, rng: random.Random) -> str:
    """``text`` with ``{slot}`` filled by a spoken reference to ``name`` (a label like cup2 drops its "the")."""
    said = _say(name, scene, rng)
    if said == name and name[-1].isdigit():
        text = text.replace(f"the {{{slot}}}", f"{{{slot}}}")
    return text.replace(f"{{{slot}}}", said)


def _one(family: str, scene: Scene, rng: random.Random, heldout: bool, learned: bool = False) -> _Part | None:
    """One command of ``family`` in ``scene``; None when the scene cannot host it."""
    names = scene.names()
    cls = {n: scene.get(n).cls for n in names}
    graspables = [n for n in names if cls[n] in ("apple", "cup", "bottle")]
    if family in ("put", "put_in", "stack"):
        dests = {
            "put": [n for n in names if cls[n] == "plate"],
            "put_in": [n for n in names if cls[n] in ("bowl", "storage_box")],
            "stack": [n for n in names if cls[n] == "cup"],
        }[family]
        objs = [n for n in graspables if family != "stack" or cls[n] == "cup"]
        pairs = [(o, d) for o in objs for d in dests if o != d]
        if not pairs:
            return None
        o, d = rng.choice(pairs)
        tid, text = _phrase(family, rng, heldout)
        ref_o = _positional(o, scene, rng) if rng.random() < 0.4 else None
        said_o = ref_o[4:] if ref_o else _say(o, scene, rng)
        said_d = _say(d, scene, rng)
        if said_o == o:  # a label reads "cup2", not "the cup2"
            text = text.replace("the {o}", "{o}")
        if said_d == d:
            text = text.replace("the {d}", "{d}")
        cmd = text.format(o=ref_o or o, d=d) if family == "stack" else text.format(o=said_o, d=said_d)
        stage = TEMPLATES["put"].goal(o, d) if family != "stack" else (P("stacked", (o, d)),)
        return _Part(tid, cmd, [SkillCall("put", (o, d))], [list(stage)])
    if family in ("open", "close", "power_on", "switch_off"):
        # the oven and the cabinet open only with taught skills; their doors start closed
        a = rng.choice(["microwave", "oven", "cabinet"]) if learned and family == "open" else "microwave"
        if family == "switch_off":
            a = rng.choice(["microwave", "oven"])
        tid, text = _phrase(family, rng, heldout)
        start = [P("powered", (a,))] if family == "switch_off" else []
        stage = list(TEMPLATES[family].goal(a))
        return _Part(tid, _said(text, "a", a, scene, rng), [SkillCall(family, (a,))], [stage], start)
    if family in ("warm_up", "roast"):
        if "apple" not in names:
            return None
        tid, text = _phrase(family, rng, heldout)
        stage = list(TEMPLATES[family].goal("apple"))
        return _Part(tid, text.format(o=_say("apple", scene, rng)), [SkillCall(family, ("apple",))], [stage])
    if family == "clean":
        targets = clean_targets(scene)
        if "storage_box" not in names or not targets:
            return None
        tid, text = _phrase(family, rng, heldout)
        stage = [P("inside", (n, "storage_box")) for n in targets]
        return _Part(tid, text.format(d=_say("storage_box", scene, rng)), [SkillCall("clean_table")], [stage])
    if family == "stack_all":
        cups = sorted(n for n in names if cls[n] == "cup")
        if len(cups) != 2:
            return None
        tid, text = _phrase(family, rng, heldout)
        plural = rng.choice(("cups", "mugs", "glasses"))
        stage = [P("stacked", (cups[0], cups[1]))]
        return _Part(tid, text.format(n=plural), [SkillCall("put", (cups[0], cups[1]))], [stage])
    unique = [n for n in graspables if len(scene.of_class(cls[n])) == 1 or rng.random() < 0.5]
    if not unique:
        return None
    o = rng.choice(unique)
    tid, text = _phrase(family, rng, heldout)
    if family in ("pick", "hand_over"):
        call = SkillCall(family, (o,))
        return _Part(tid, _said(text, "o", o, scene, rng), [call], [list(TEMPLATES[family].goal(o))])
    if family in ("take_out", "put_down"):
        sources = [n for n in names if cls[n] in ("microwave", "bowl", "storage_box", "plate")]
        if family == "take_out":
            sources = [n for n in sources if cls[n] != "plate"]
        if not sources:
            return None
        src = rng.choice(sources)
        start = [P("on" if cls[src] == "plate" else "inside", (o, src))]
        if family == "take_out":
            text = _said(text, "s", src, scene, rng)
        return _Part(tid, _said(text, "o", o, scene, rng), [SkillCall("put_down", (o,))], [[P("on_table", (o,))]],
                     start)  # fmt: skip
    if family == "put_beside":
        others = [n for n in names if n != o and kind_of_label(n) in (Kind.GRASPABLE, Kind.CONTAINER)]
        d = rng.choice(others)
        text = _said(_said(text, "o", o, scene, rng), "d", d, scene, rng)
        return _Part(tid, text, [SkillCall("put_beside", (o, d))], [[P("beside", (o, d))]])
    if family == "put_many":
        dests = [n for n in names if cls[n] in ("bowl", "storage_box")]
        second = [n for n in graspables if n != o]
        if not dests or not second:
            return None
        o2, d = rng.choice(second), rng.choice(dests)
        text = _said(_said(_said(text, "o", o, scene, rng), "o2", o2, scene, rng), "d", d, scene, rng)
        calls = [SkillCall("put", (o, d)), SkillCall("put", (o2, d))]
        return _Part(tid, text, calls, [[P("inside", (o, d)), P("inside", (o2, d))]])
    if family in STAGED:
        a = "microwave"
        stages_of, start_of = STAGED[family]
        text = _said(_said(text, "o", o, scene, rng), "a", a, scene, rng)
        return _Part(tid, text, [], stages_of(o, a), start_of(o, a))
    raise KeyError(family)


# which task's scenes host each family (their objects, their door states)
SCENES_FOR = {
    "put": ("put_stack", "warm_up_apple"),
    "put_in": ("clean_table", "warm_up_apple", "put_stack"),
    "stack": ("put_stack",),
    "open": ("open_microwave",),
    "close": ("close_microwave",),
    "power_on": ("power_on_microwave",),
    "warm_up": ("warm_up_apple",),
    "roast": ("roast_apple",),
    "clean": ("clean_table",),
    "pick": ("put_stack", "warm_up_apple", "clean_table"),
    "hand_over": ("put_stack", "warm_up_apple", "clean_table"),
    "take_out": ("warm_up_apple", "clean_table", "put_stack"),
    "switch_off": ("power_on_microwave",),
    "put_down": ("put_stack", "warm_up_apple", "clean_table"),
    "put_beside": ("put_stack", "warm_up_apple", "clean_table"),
    "put_many": ("clean_table", "put_stack"),
    "stack_all": ("put_stack",),
    "in_and_close": ("warm_up_apple", "put_stack"),
    "open_and_put": ("warm_up_apple", "put_stack"),
    "out_and_close": ("warm_up_apple", "put_stack"),
}
COMPOSABLE = ("put", "put_in", "stack", "stack_all", "open", "power_on", "pick", "hand_over", "put_down", "put_beside")
HOLDS_AFTER = ("pick", "hand_over")  # a family that leaves the hand full ends a composition


def generate(
    n: int, heldout: bool, seed: int = 0, learned: list[LearnedSkill] | None = None, compose_p: float = 0.4
) -> Iterator[Example]:
    """``n`` examples of the train or the held-out split (phrasings and scenes disjoint), each reachable.

    A composition joins 2–4 families' commands (``first …, then …``); its stages are theirs in order.
    """
    rng = random.Random(seed * 2 + heldout)
    seeds = HELDOUT_SEEDS if heldout else TRAIN_SEEDS
    made = 0
    tries = 0
    while made < n:
        tries += 1
        if tries > 50 * n:
            raise RuntimeError(f"could only make {made} of {n} feasible examples")
        family = rng.choice(list(SCENES_FOR))
        composed = family in COMPOSABLE and family not in HOLDS_AFTER and rng.random() < compose_p
        task = rng.choice(SCENES_FOR[family])
        scene_seed = rng.choice(seeds)
        inst = instance(task, scene_seed)
        first = _one(family, inst.scene, rng, heldout, bool(learned))
        if first is None:
            continue
        parts = [first]
        if composed:
            k = rng.choice((2, 2, 2, 3, 3, 4))
            while len(parts) < k:
                options = [f for f in COMPOSABLE if task in SCENES_FOR[f] and f != parts[-1].tid.split("/")[0]]
                part = _one(rng.choice(options or [family]), inst.scene, rng, heldout, bool(learned))
                if part is None or part.stages in [q.stages for q in parts]:
                    break
                parts.append(part)
                if part.tid.split("/")[0] in HOLDS_AFTER:
                    break
            if len(parts) < 2:
                continue
        start = [f for q in parts for f in q.start]
        stages = tuple(tuple(st) for q in parts for st in q.stages)
        cmd, tid = parts[0].text, parts[0].tid
        for q in parts[1:]:
            joins = [(i, j) for i, j in enumerate(JOINERS) if (i % HELDOUT_EVERY == HELDOUT_EVERY - 1) == heldout]
            ji, joiner = rng.choice(joins)
            cmd = joiner.format(a=cmd, b=q.text)
            tid = f"{tid}+{q.tid}+join/{ji}"
        if rng.random() < WRAP_P and not any(cmd.lower().startswith(w.split("{c}")[0]) for w in WRAPS if w[0] != "{"):
            wrap = [(i, w) for i, w in enumerate(WRAPS) if (i % HELDOUT_EVERY == HELDOUT_EVERY - 1) == heldout]
            wi, w = rng.choice(wrap)
            if not (family == "hand_over" and "for me" in w):
                cmd, tid = w.format(c=cmd), f"{tid}+wrap/{wi}"
        try:
            found = search(stages, inst.scene, learned=learned or (), open_doors=inst.open_doors, facts=start)
        except NoPlanError:
            continue
        if found.teach or not found.calls:
            continue
        calls = [c for q in parts for c in q.calls]
        if start or not all(q.calls for q in parts):
            calls = list(found.calls)
        try:
            plan = expand(calls, learned or (), inst.scene) if calls else found.plan
        except (KeyError, ValueError):
            continue
        goal = final_goal(stages)
        v = check(plan, inst.scene, goal, open_doors=inst.open_doors, learned=learned or (), facts=start)
        if not v.feasible:  # the search's calls, in the templates' words where those reach the goal too
            calls, plan = list(found.calls), found.plan
            again = expand(calls, learned or (), inst.scene)
            if check(again, inst.scene, goal, open_doors=inst.open_doors, learned=learned or (), facts=start).feasible:
                plan = again
        uses_learned = any(c.name == "dmp_publish" for c in plan.calls())
        resolved, question = resolve_references(cmd, inst.scene)
        if question is not None:
            continue
        made += 1
        yield Example(
            command=cmd,
            resolved=resolved,
            seed=scene_seed,
            task=task,
            family=family if not composed else f"{family}+",
            template=tid,
            skills=[str(c) for c in calls],
            plan=plan_to_json(plan),
            goal=[str(p) for p in goal],
            learned=uses_learned,
            split="heldout" if heldout else "train",
            stages=[[str(p) for p in st] for st in stages],
            start=[str(p) for p in start],
            objects=inst.scene.names(),
        )


def write(path: Path, examples: Iterator[Any], with_plan: bool = True) -> int:
    """Write examples as JSON lines (also readable by ``plan-eval``: command, seed, goal, task)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    count = 0
    with path.open("w") as f:
        for e in examples:
            f.write((e.to_json(with_plan) if isinstance(e, Example) else e.to_json()) + "\n")
            count += 1
    return count


def templates_of(path: Path) -> set[str]:
    """Every phrasing template id used in a corpus file (a composed command counts each of its parts)."""
    out: set[str] = set()
    for line in path.read_text().splitlines():
        if line.strip():
            out.update(json.loads(line)["template"].split("+"))
    return out
