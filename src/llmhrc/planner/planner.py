"""The planner: a command and a scene in, a validated, feasibility-checked plan (or a question) out.

One command: resolve "the left cup" through Algorithm 1's labels, or ask which cup
is meant; build the paper's prompt; ask the model for JSON that follows the plan's
schema; parse it (JSON, or the paper's Pythonic code through the AST whitelist);
validate it against the library and the scene; on any problem, one repair round that
shows the model what was wrong; then check feasibility against the goal. An answer
that is still invalid raises ``PlanRejectedError`` — the robot does not move.
"""

from __future__ import annotations

import json
import re
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import TypeVar

from llmhrc.core import MotionCall, Plan, Scene, SubTask, UnknownObjectError
from llmhrc.core.catalog import object_classes
from llmhrc.core.goals import Goal, Predicate
from llmhrc.core.jsonsafe import loads
from llmhrc.core.text import command_text
from llmhrc.planner.ambiguity import Clarification, missing_objects, resolve_references
from llmhrc.planner.backends.base import Completion, LLMBackend, Message
from llmhrc.planner.clauses import split_clauses
from llmhrc.planner.code import PlanParseError, normalise_code, parse_code
from llmhrc.planner.confirm import CONFIRM, confirmation, doubt, unknown_actions
from llmhrc.planner.feasibility import Verdict, check
from llmhrc.planner.needs import shortfalls
from llmhrc.planner.plurals import complete_plurals
from llmhrc.planner.prompt import EXAMPLE_CALLS, EXAMPLE_COMMAND, system_prompt
from llmhrc.planner.schema import plan_from_json, plan_schema, plan_to_json
from llmhrc.planner.search import NoPlanError, search
from llmhrc.planner.skill_mode import skill_prompt, skill_schema, skills_from_json, skills_to_json
from llmhrc.planner.understanding import (
    MAX_STAGES,
    Refusal,
    Understood,
    capabilities,
    read_understanding,
    understanding_prompt,
    understanding_schema,
)
from llmhrc.planner.validate import PlanRejectedError, validate
from llmhrc.skills import LearnedSkill, library_with
from llmhrc.skills.naming import match_skill, skill_key
from llmhrc.skills.templates import SkillCall, by_name_only, expand

T = TypeVar("T")
MAX_ANSWER_CHARS = 4000  # of a rejected answer, shown back to the model
MODES = ("goal", "skills", "motions")


@dataclass(frozen=True)
class PlanResult:
    """A plan that validated.

    Attributes:
        command: the command as planned (references resolved to labels).
        plan: the typed plan, carrying its goal when one was known.
        verdict: the feasibility check.
        attempts: 1, or 2 when the repair round was needed.
        latency_s: wall time of planning, model calls included.
        answers: the model's raw answers, in order.
        problems: what was wrong with the first answer when a repair was needed.
        notes: adjustments made to the answer (e.g. a skill name snapped to the library's).
        understood: the goal the command was understood as (goal mode), shown before the plan.
        teach: (sub-task index, why) of each step a person must teach first (goal mode).
        search_s: wall time of the plan search (goal mode).
    """

    command: str
    plan: Plan
    verdict: Verdict
    attempts: int
    latency_s: float
    answers: tuple[str, ...]
    problems: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    understood: Understood | None = None
    teach: tuple[tuple[int, str], ...] = ()
    search_s: float = 0.0


def format_instructions() -> str:
    """How to answer: JSON of the plan's schema, shown on the paper's instructive example."""
    example = Plan((SubTask(EXAMPLE_COMMAND, EXAMPLE_CALLS),))
    return (
        'Answer with JSON only: {"subtasks": [{"description": ..., "calls": [{"function": ..., <arguments>}]}]}. '
        "A short-horizon task is one sub-task whose description is the task; a long-horizon task is several "
        "sub-tasks in order, each with its own motion functions. Also state what the plan leaves true, as "
        '"goal": stages of facts, e.g. [["on(apple, plate)"]]; the plan is checked against it. '
        "The example above as JSON:\n" + json.dumps(plan_to_json(example), separators=(",", ":"))
    )


@dataclass
class Planner:
    """Plans commands with ``backend``; ``learned`` are the DMP library's skills.

    Attributes:
        backend: the language model.
        learned: taught skills the plan may play with ``dmp_publish``.
        max_tokens: answer budget; None = sized to the schema's bounds, so a schema-following
            answer always fits; a longer one is cut (``finish_reason=length``) and rejected.
        repair: allow one repair round.
        max_subtasks, max_calls: the schema's bounds (sub-tasks per plan, calls per sub-task).
        mode: ``goal`` — the model translates the command into the understood goal (or a refusal)
            and a search finds the plan (``planner.understanding``, ``planner.search``); ``motions`` —
            the model writes motion calls (the paper's way); ``skills`` — it picks sub-task
            templates that code expands (``planner.skill_mode``).
        confirm: in goal mode, ask the person to confirm an understood goal that reads far from the
            command (``planner.confirm``).
        examples: solved examples for a command — (command, answer) pairs shown to the
            model as earlier turns (retrieval-augmented few-shot); None for zero-shot.
        second_look: goal mode: examples for one more translation when the first ends in a refusal
            or a goal to confirm (a zero-shot answer's usual misses); its outcome is final unless its
            answers are invalid, when the first stands. None: the first outcome stands.
        interrupt: called before each request to the model; it raises to end planning (the Session's
            stop: a command with many steps asks the model many times).
    """

    backend: LLMBackend
    learned: list[LearnedSkill] = field(default_factory=list)
    max_tokens: int | None = None
    repair: bool = True
    max_subtasks: int = 6
    max_calls: int = 9
    mode: str = "motions"
    examples: Callable[[str], list[tuple[str, str]]] | None = None
    confirm: bool = True
    second_look: Callable[[str], list[tuple[str, str]]] | None = None
    interrupt: Callable[[], None] | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"planner mode must be one of {', '.join(MODES)}, not {self.mode!r}")

    def token_budget(self) -> int:
        """Tokens the longest answer the schema allows takes, pretty-printed (~28 per call or skill)."""
        if self.max_tokens:
            return self.max_tokens
        if self.mode == "goal":
            return 24 + MAX_STAGES * 6 * 12  # ~12 tokens a fact; six facts per stage fit
        if self.mode == "skills":
            return 16 + self.max_subtasks * 40
        return 16 + self.max_subtasks * (48 + self.max_calls * 28)

    def messages(
        self, command: str, scene: Scene, examples: Callable[[str], list[tuple[str, str]]] | None = None
    ) -> list[Message]:
        """The conversation for ``command``: the system prompt, solved examples (``examples``, by
        default the planner's own) as earlier turns, the command."""
        examples = examples or self.examples
        shots: list[Message] = []
        for cmd, answer in examples(command) if examples else ():
            shots += [{"role": "user", "content": cmd}, {"role": "assistant", "content": answer}]
        if self.mode == "goal":
            system = understanding_prompt(scene, self.learned)
            return [{"role": "system", "content": system}, *shots, {"role": "user", "content": command}]
        if self.mode == "skills":
            # a skill only callable by name comes with a solved example of its own (its description)
            # when the command says its action ("wipe" for wipe_plate); shown always, it lures the
            # small model into calling it for everything
            taught: list[Message] = []
            words = set(re.findall(r"[a-z]+", command.lower()))
            for s in by_name_only(self.learned):
                if skill_key(s.name)[0] not in words:
                    continue
                answer = json.dumps(skills_to_json([SkillCall("skill", (s.name,))]), separators=(",", ":"))
                taught += [{"role": "user", "content": s.description}, {"role": "assistant", "content": answer}]
            system = skill_prompt(scene, self.learned)
            return [{"role": "system", "content": system}, *taught, *shots, {"role": "user", "content": command}]
        system = system_prompt(scene, [(s.name, s.description) for s in self.learned], library_with(self.learned))
        return [
            {"role": "system", "content": system + "\n\n" + format_instructions()},
            *shots,
            {"role": "user", "content": command},
        ]

    def schema(self, scene: Scene) -> dict:
        if self.mode == "goal":
            return understanding_schema(scene)
        if self.mode == "motions":  # the plan, and the goal it reaches (checked against it)
            out = plan_schema(
                scene.names(), library_with(self.learned), [s.name for s in self.learned], self.max_subtasks,
                self.max_calls,
            )  # fmt: skip
            out["properties"]["goal"] = understanding_schema(scene)["anyOf"][0]["properties"]["goal"]
            return out
        if self.mode == "skills":
            return skill_schema(scene.names(), self.max_subtasks, [s.name for s in by_name_only(self.learned)])
        return plan_schema(
            scene.names(), library_with(self.learned), [s.name for s in self.learned], self.max_subtasks, self.max_calls
        )

    def plan(
        self,
        command: str,
        scene: Scene,
        goal: Goal = (),
        open_doors: Iterable[str] = (),
        facts: Iterable[Predicate] = (),
        understood: Understood | None = None,
    ) -> PlanResult | Clarification | Refusal:
        """Plan ``command`` in ``scene``; a ``Clarification`` when it names an ambiguous object (or, in
        goal mode, when the understood goal needs confirming); a ``Refusal`` (goal mode) when it is not
        something this robot can be asked to do here.

        ``facts`` are known about the start besides what ``scene`` shows (``powered(oven)``);
        ``understood`` skips the translation (a goal the person confirmed).

        Raises:
            UnknownObjectError: the command names an object class the scene does not hold, or needs more
                of a class than it holds (not in goal mode: there it is a ``no_object`` or ``too_few`` refusal).
            CommandError: the command is empty, too long or not plain text.
            PlanRejectedError: the answer is invalid after the repair round (in goal mode, unless the
                command asks for an action no skill does: then that is a ``no_skill`` refusal).
            LLMError: the model could not be asked.
        """
        command = command_text(command)
        missing = missing_objects(command, scene, object_classes())
        if missing:
            if self.mode == "goal":
                return Refusal("no_object", missing[0], command, capabilities(scene, self.learned))
            raise UnknownObjectError(
                missing[0], scene.names(), f"perception sees no {missing[0]}: rescan, or rephrase with these objects"
            )
        short = [s for s in shortfalls(command, scene) if s.seen > 0]
        if short:
            if self.mode == "goal":
                return Refusal("too_few", short[0].message(), command, capabilities(scene, self.learned))
            cls = short[0].cls
            raise UnknownObjectError(f"{cls}{short[0].seen + 1}", scene.names(), f"{short[0].message()}: rescan")
        resolved, question = resolve_references(command, scene)
        if question is not None:
            return question
        t0 = time.perf_counter()
        if self.mode == "goal":
            try:
                out = self._plan_goal(resolved, scene, open_doors, facts, understood, t0)
            except PlanRejectedError:
                actions = unknown_actions(resolved, scene, self._taught_actions())
                if not actions:
                    raise
                # no valid goal, and a verb none of the skills does: that verb is the reason
                return Refusal("no_skill", actions[0], command, capabilities(scene, self.learned))
            if understood is None and self.second_look is not None and _doubtful(out):
                try:
                    return self._plan_goal(resolved, scene, open_doors, facts, None, t0, self.second_look)
                except PlanRejectedError:
                    return out  # no valid second answer: the first outcome stands
            return out

        def read(c: Completion) -> tuple[tuple[Plan, Verdict, list[str], Understood | None] | None, list[str]]:
            plan, problems, notes = self.read_answer(c.text, c.finish_reason, resolved, scene)
            if plan is None or problems:
                return None, problems
            stated = self._stated_goal(c.text, scene, problems)
            if problems:
                return None, problems
            plan = Plan(plan.subtasks, stated.goal if stated else tuple(goal))
            verdict = check(plan, scene, open_doors=open_doors, learned=self.learned, facts=facts)
            if stated is not None and not verdict.feasible:
                return None, [f"the plan does not reach the goal it states: {verdict.reason}"]
            return (plan, verdict, notes, stated), []

        messages = self.messages(resolved, scene)
        got, answers, first_problems, attempt = self._ask(messages, self.schema(scene), read, repair_request)
        plan, verdict, notes, stated = got
        return PlanResult(
            resolved,
            plan,
            verdict,
            attempt,
            time.perf_counter() - t0,
            tuple(answers),
            tuple(first_problems),
            tuple(notes),
            stated,
        )

    def _ask(
        self,
        messages: list[Message],
        schema: dict,
        read: Callable[[Completion], tuple[T | None, list[str]]],
        repair: Callable[[list[str]], str],
    ) -> tuple[T, list[str], list[str], int]:
        """Ask the model, and once more with the problems ``read`` finds in its answer: (what ``read``
        made of the answer, the answers, the first answer's problems, attempts).

        Raises:
            PlanRejectedError: the answer still has problems after the repair round.
        """
        answers: list[str] = []
        first_problems: list[str] = []
        for attempt in (1, 2):
            if self.interrupt is not None:
                self.interrupt()
            c = self.backend.complete(messages, schema, self.token_budget())
            answers.append(c.text)
            got, problems = read(c)
            if got is not None and not problems:
                return got, answers, first_problems, attempt
            if attempt == 1:
                first_problems = problems
            if attempt == 2 or not self.repair:
                raise PlanRejectedError(problems, c.text)
            messages = with_repair(messages, c.text, repair(problems))
        raise AssertionError("unreachable")

    def _taught_actions(self) -> list[str]:
        """The action of each taught skill (``wipe`` of ``wipe_plate``): words the robot also does."""
        return [skill_key(t.name)[0] for t in self.learned]

    def _stated_goal(self, text: str, scene: Scene, problems: list[str]) -> Understood | None:
        """The goal a motions-mode answer states beside its plan (``"goal": [[facts], …]``), if it states one."""
        if self.mode != "motions":
            return None
        try:
            data = json.loads(text)
        except json.JSONDecodeError:
            return None  # the paper's code style states no goal
        if not isinstance(data, dict) or "goal" not in data:
            return None
        try:
            got = read_understanding({"goal": data["goal"]}, scene)
        except PlanParseError as e:
            problems.append(f"the stated goal: {e}")
            return None
        return got if isinstance(got, Understood) else None

    def _plan_goal(
        self,
        command: str,
        scene: Scene,
        open_doors: Iterable[str],
        facts: Iterable[Predicate],
        understood: Understood | None,
        t0: float,
        examples: Callable[[str], list[tuple[str, str]]] | None = None,
    ) -> PlanResult | Clarification | Refusal:
        """Goal mode: translate (one repair round), refuse or confirm, then search for the plan."""
        answers: list[str] = []
        first_problems: list[str] = []
        attempts = 0
        if understood is None:
            understood_or, answers, first_problems, attempts = self._understand(command, scene, examples)
            if isinstance(understood_or, Refusal):
                return Refusal(understood_or.kind, understood_or.about, command, capabilities(scene, self.learned))
            understood = Understood(complete_plurals(command, understood_or.stages, scene))
            if self.confirm:
                why = doubt(command, understood, scene, taught=self._taught_actions())
                if why is not None:
                    return confirmation(understood, why)
        try:
            words = set(re.findall(r"[a-z]+", command.lower()))
            said = [k.name for k in by_name_only(self.learned) if skill_key(k.name)[0] in words]
            found = search(
                understood.stages, scene, learned=self.learned, open_doors=open_doors, facts=facts, by_name=said
            )
        except NoPlanError as e:
            return Refusal("unreachable", str(e), command, capabilities(scene, self.learned))
        if not found.calls:
            return Refusal("already_done", understood.words(), command)
        verdict = check(found.plan, scene, open_doors=open_doors, learned=self.learned, facts=facts)
        return PlanResult(
            command,
            found.plan,
            verdict,
            max(attempts, 1),
            time.perf_counter() - t0,
            tuple(answers),
            tuple(first_problems),
            (),
            understood,
            found.teach,
            found.seconds,
        )

    def _understand(
        self, command: str, scene: Scene, examples: Callable[[str], list[tuple[str, str]]] | None
    ) -> tuple[Understood | Refusal, list[str], list[str], int]:
        """The command's goal, each of its steps translated by itself (``planner.clauses``) where it
        has several that stand alone; the whole command where a step is refused or the stages are too many."""
        steps = split_clauses(command)
        if len(steps) > 1:
            answers: list[str] = []
            stages: list[Goal] = []
            attempts = 1
            try:
                for step in steps:
                    got, said, _, tries = self._translate(step, scene, examples)
                    answers += said
                    attempts = max(attempts, tries)
                    if isinstance(got, Refusal):
                        break
                    stages += got.stages
                else:
                    if len(stages) <= MAX_STAGES:
                        return Understood(tuple(stages)), answers, [], attempts
            except PlanRejectedError:
                pass  # a step the model could not translate: the command as a whole may yet be
        return self._translate(command, scene, examples)

    def _translate(
        self, command: str, scene: Scene, examples: Callable[[str], list[tuple[str, str]]] | None
    ) -> tuple[Understood | Refusal, list[str], list[str], int]:
        """One translation with one repair round: (the understanding, the answers, the first answer's
        problems, attempts); ``PlanRejectedError`` when the repaired answer is still invalid."""

        def read(c: Completion) -> tuple[Understood | Refusal | None, list[str]]:
            try:
                if c.finish_reason == "length":
                    raise PlanParseError(f"the answer was cut off at {self.token_budget()} tokens: be shorter")
                return read_understanding(loads(c.text, what="the answer"), scene, command), []
            except (PlanParseError, ValueError) as e:
                return None, [str(e)]

        return self._ask(self.messages(command, scene, examples), self.schema(scene), read, understanding_repair)

    def read_answer(
        self, text: str, finish_reason: str, command: str, scene: Scene
    ) -> tuple[Plan | None, list[str], list[str]]:
        """(plan, problems, notes) of one answer."""
        if finish_reason == "length":
            return (
                None,
                [f"the answer was cut off at {self.token_budget()} tokens (finish_reason=length): be shorter"],
                [],
            )
        if self.mode == "skills":
            try:
                plan = expand(skills_from_json(json.loads(text)), self.learned, scene)
            except json.JSONDecodeError as e:
                return None, [f"the answer is not JSON ({e.msg} at char {e.pos})"], []
            except (PlanParseError, ValueError, KeyError) as e:
                return None, [str(e)], []
            return Plan(plan.subtasks), validate(plan, scene, self.learned), []
        library = library_with(self.learned)
        try:
            plan = plan_from_json(json.loads(text), library)
        except json.JSONDecodeError as je:
            try:  # a model without structured output may answer in the paper's code style
                plan = parse_code(normalise_code(text), list(library), command=command)
            except PlanParseError as ce:
                return None, [f"the answer is neither JSON ({je.msg} at char {je.pos}) nor the paper's code ({ce})"], []
        except PlanParseError as e:
            return None, [str(e)], []
        plan, notes = self._snap_skill_names(plan)
        if not plan.long_horizon and plan.subtasks and not plan.subtasks[0].description:
            plan = Plan((SubTask(command, plan.subtasks[0].calls),))
        return plan, validate(plan, scene, self.learned), notes

    def _snap_skill_names(self, plan: Plan) -> tuple[Plan, list[str]]:
        """``dmp_publish(close_oven_handle)`` → ``dmp_publish(close_oven)`` when that is the library's name."""
        names = [s.name for s in self.learned]
        notes: list[str] = []
        subtasks = []
        for st in plan.subtasks:
            calls = []
            for c in st.calls:
                if c.name == "dmp_publish" and c.args and isinstance(c.args[0], str) and c.args[0] not in names:
                    m = match_skill(c.args[0], names)
                    if m is not None:
                        notes.append(f"skill {c.args[0]!r} is the library's {m!r}")
                        c = MotionCall(c.name, (m, *c.args[1:]))
                calls.append(c)
            subtasks.append(SubTask(st.description, tuple(calls)))
        return Plan(tuple(subtasks), plan.goal), notes


def _doubtful(out: PlanResult | Clarification | Refusal) -> bool:
    """Whether a goal-mode outcome is one a second translation should check: a refusal, or a goal to confirm."""
    return isinstance(out, Refusal) or (isinstance(out, Clarification) and out.cls == CONFIRM)


def with_repair(messages: list[Message], answer: str, request: str) -> list[Message]:
    """The conversation for the repair round: the rejected answer (cut to ``MAX_ANSWER_CHARS``), then ``request``."""
    return [
        *messages,
        {"role": "assistant", "content": answer[:MAX_ANSWER_CHARS]},
        {"role": "user", "content": request},
    ]


def understanding_repair(problems: list[str]) -> str:
    listed = "\n".join(f"- {p}" for p in problems)
    return (
        f"Your answer was rejected:\n{listed}\n"
        'Answer again with JSON only: {"goal": [[facts], ...]} using only this scene\'s objects, or a refusal.'
    )


def repair_request(problems: list[str]) -> str:
    """The repair round's message: the answer's problems, and what to do."""
    listed = "\n".join(f"- {p}" for p in problems)
    return (
        f"Your plan was rejected:\n{listed}\n"
        "Answer again with the whole corrected plan, as JSON in the same format, using only the motion "
        "functions and object names given."
    )
