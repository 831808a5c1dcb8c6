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
from dataclasses import asdict, dataclass
from pathlib import Path

from llmhrc.core import Scene
from llmhrc.core.catalog import NOUNS
from llmhrc.planner.ambiguity import resolve_references
from llmhrc.planner.feasibility import check
from llmhrc.planner.schema import plan_to_json
from llmhrc.robot.sim.tasks import instance
from llmhrc.skills.learned import LearnedSkill
from llmhrc.skills.templates import SkillCall, clean_targets, expand

# phrasing templates per family; {o} object, {d} destination, {a} appliance
PHRASES: dict[str, tuple[str, ...]] = {
    "put": (
        "put the {o} on the {d}", "place the {o} onto the {d}", "move the {o} to the {d}",
        "set the {o} down on the {d}", "pick up the {o} and put it on the {d}", "can you put the {o} on the {d}",
        "take the {o} and place it on the {d}", "I want the {o} on the {d}",
    ),
    "put_in": (
        "put the {o} in the {d}", "place the {o} into the {d}", "drop the {o} into the {d}",
        "put the {o} away in the {d}", "store the {o} in the {d}", "move the {o} into the {d}",
        "pick up the {o} and put it in the {d}", "please put the {o} inside the {d}",
    ),
    "stack": (
        "stack {o} on {d}", "put {o} on top of {d}", "place {o} on {d}", "stack {o} onto {d}",
        "set {o} on top of {d}", "pile {o} on {d}",
    ),
    "open": (
        "open the {a}", "open the {a} door", "please open the {a}", "pull the {a} door open",
        "can you open the {a}", "open up the {a}", "get the {a} open",
    ),
    "close": (
        "close the {a}", "shut the {a}", "close the {a} door", "please shut the {a} door", "push the {a} door closed",
        "can you close the {a}",
    ),
    "power_on": (
        "power on the {a}", "turn on the {a}", "switch on the {a}", "start the {a}", "turn the {a} on",
        "switch the {a} on",
    ),
    "warm_up": (
        "warm up the {o}", "heat the {o}", "heat the {o} in the microwave", "warm the {o} using the microwave",
        "microwave the {o}", "make the {o} warm",
    ),
    "roast": (
        "roast the {o}", "roast the {o} in the oven", "bake the {o}", "bake the {o} in the oven",
        "cook the {o} in the oven",
    ),
    "clean": (
        "clean the table", "clear the table", "tidy up the table", "put everything on the table into the {d}",
        "clean up the table", "put all the cups and bottles in the {d}",
    ),
}  # fmt: skip
JOINERS = ("{a}, then {b}", "{a} and then {b}", "first {a}, then {b}", "{a} and {b}")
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


def _one(
    family: str, scene: Scene, rng: random.Random, heldout: bool, learned: bool = False
) -> tuple[str, str, list[SkillCall]] | None:
    """(template id, command, skill calls) of one family in ``scene``; None when the scene cannot host it."""
    names = scene.names()
    graspables = [n for n in names if scene.get(n).cls in ("apple", "cup", "bottle")]
    if family in ("put", "put_in", "stack"):
        dests = {
            "put": [n for n in names if scene.get(n).cls == "plate"],
            "put_in": [n for n in names if scene.get(n).cls in ("bowl", "storage_box")],
            "stack": [n for n in names if scene.get(n).cls == "cup"],
        }[family]
        objs = [n for n in graspables if family != "stack" or scene.get(n).cls == "cup"]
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
        return tid, cmd, [SkillCall("put", (o, d))]
    if family in ("open", "close", "power_on"):
        # the oven and the cabinet open only with taught skills; their doors start closed
        a = rng.choice(["microwave", "oven", "cabinet"]) if learned and family == "open" else "microwave"
        tid, text = _phrase(family, rng, heldout)
        return tid, text.format(a=_say(a, scene, rng)), [SkillCall(family, (a,))]
    if family in ("warm_up", "roast"):
        if "apple" not in names:
            return None
        tid, text = _phrase(family, rng, heldout)
        return tid, text.format(o=_say("apple", scene, rng)), [SkillCall(family, ("apple",))]
    if family == "clean":
        targets = clean_targets(scene)
        if "storage_box" not in names or not targets:
            return None
        tid, text = _phrase(family, rng, heldout)
        return tid, text.format(d=_say("storage_box", scene, rng)), [SkillCall("clean_table")]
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
}
COMPOSABLE = ("put", "put_in", "stack", "open", "power_on")


def generate(
    n: int, heldout: bool, seed: int = 0, learned: list[LearnedSkill] | None = None, compose_p: float = 0.2
) -> Iterator[Example]:
    """``n`` feasible examples of the train or the held-out split (phrasings and scenes disjoint)."""
    rng = random.Random(seed * 2 + heldout)
    seeds = HELDOUT_SEEDS if heldout else TRAIN_SEEDS
    made = 0
    tries = 0
    while made < n:
        tries += 1
        if tries > 50 * n:
            raise RuntimeError(f"could only make {made} of {n} feasible examples")
        family = rng.choice(list(SCENES_FOR))
        composed = family in COMPOSABLE and rng.random() < compose_p
        task = rng.choice(SCENES_FOR[family])
        scene_seed = rng.choice(seeds)
        inst = instance(task, scene_seed)
        first = _one(family, inst.scene, rng, heldout, bool(learned))
        if first is None:
            continue
        tid, cmd, calls = first
        if composed:
            second_family = rng.choice([f for f in COMPOSABLE if f != family and task in SCENES_FOR[f]] or [family])
            second = _one(second_family, inst.scene, rng, heldout, bool(learned))
            if second is None or second[2] == calls:
                continue
            joins = [(i, j) for i, j in enumerate(JOINERS) if (i % HELDOUT_EVERY == HELDOUT_EVERY - 1) == heldout]
            ji, joiner = rng.choice(joins)
            cmd = joiner.format(a=cmd, b=second[1])
            tid = f"{tid}+{second[0]}+join/{ji}"
            calls = calls + second[2]
        plan = expand(calls, learned or (), inst.scene)
        uses_learned = any(c.name == "dmp_publish" for c in plan.calls())
        v = check(plan, inst.scene, open_doors=inst.open_doors, learned=learned or ())
        if not v.feasible:
            continue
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
            goal=[str(p) for p in plan.goal],
            learned=uses_learned,
            split="heldout" if heldout else "train",
        )


def write(path: Path, examples: Iterator[Example], with_plan: bool = True) -> int:
    """Write examples as JSON lines (also readable by ``plan-eval``: command, seed, goal, task)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    count = 0
    with path.open("w") as f:
        for e in examples:
            f.write(e.to_json(with_plan) + "\n")
            count += 1
    return count


def templates_of(path: Path) -> set[str]:
    """Every phrasing template id used in a corpus file (a composed command counts each of its parts)."""
    out: set[str] = set()
    for line in path.read_text().splitlines():
        if line.strip():
            out.update(json.loads(line)["template"].split("+"))
    return out
