"""Fuzz: 14,000 generated LLM answers through the parser and the validator. No crash, nothing executes."""

import builtins
import contextlib
import json
import string

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from llmhrc.core import Plan
from llmhrc.planner.backends.base import LLMBackend
from llmhrc.planner.planner import Planner
from llmhrc.robot.sim.tasks import instance
from llmhrc.skills import BASIC_LIBRARY, LearnedSkill

SCENE = instance("warm_up_apple", 0).scene
LEARNED = [LearnedSkill("open_oven_handle", "approach", "oven_handle", grasps=True)]
NAMES = [*SCENE.names(), "init", "apple_above", "microwave_inside", "banana", "__class__", "os", ""]
FUNCTIONS = [*BASIC_LIBRARY, "dmp_publish", "exec", "eval", "__import__", "open", "execute", "fly"]
SETTINGS = settings(max_examples=6000, deadline=None, database=None, suppress_health_check=list(HealthCheck))


class _NoModel(LLMBackend):
    def complete(self, messages, schema=None, max_tokens=1024):
        raise AssertionError("the fuzz never asks a model")


PLANNER = Planner(_NoModel(), LEARNED)

scalars = st.one_of(
    st.none(), st.booleans(), st.integers(-1000, 1000), st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(NAMES), st.text(max_size=12),
)  # fmt: skip
json_any = st.recursive(
    scalars, lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4), max_leaves=12
)
call = st.fixed_dictionaries(
    {"function": st.sampled_from(FUNCTIONS) | st.text(max_size=6)},
    optional={k: scalars | json_any for k in ("target", "object", "command", "radius", "angle", "degree", "name", "x")},
)
subtask = st.fixed_dictionaries(
    {"calls": st.lists(call | json_any, max_size=5)}, optional={"description": scalars | json_any}
)
plan_like = st.fixed_dictionaries({"subtasks": st.lists(subtask | json_any, max_size=4)}) | json_any

arg = st.one_of(
    st.sampled_from(NAMES), st.integers(-500, 500).map(str), st.floats(-1e3, 1e3).map(repr), st.just("'open'"),
    st.just("apple.__class__"), st.just("[x for x in y]"), st.just("lambda: 0"), st.just("f(g)"), st.just("**k"),
    st.just("a=1"), st.just("-(-3)"), st.just('"""'),
)  # fmt: skip
code_line = st.one_of(
    st.builds(lambda f, a: f"{f}({', '.join(a)})", st.sampled_from(FUNCTIONS), st.lists(arg, max_size=3)),
    st.sampled_from([
        "import os", "from os import system", "exec('open(\"/tmp/llmhrc_fuzz_pwned\", \"w\")')",
        "__import__('os').system('touch /tmp/llmhrc_fuzz_pwned')", "sub-tasks = ['open the microwave', 'close it']",
        "for sub-task in sub-tasks:", "    execute(sub-task)", "def open_the_microwave():", "    gripper_control(open)",
        "x = [i for i in range(9)]", "while True: pass", "class A: pass", "global g", "```python", "```",
        "move\\_to\\_position(object2\\_above/inside)", "# comment", "", "    ", "@decorator", "yield 1", "try:",
    ]),
    st.text(alphabet=string.printable, max_size=30),
)  # fmt: skip
code_answer = st.lists(code_line, max_size=8).map("\n".join)


@contextlib.contextmanager
def _nothing_may_execute():
    """exec and eval refuse while the planner reads an answer (hypothesis itself uses exec)."""

    def refuse(*a, **k):
        raise AssertionError("exec/eval was called on model output")

    saved = builtins.exec, builtins.eval
    builtins.exec, builtins.eval = refuse, refuse
    try:
        yield
    finally:
        builtins.exec, builtins.eval = saved


def _read(text: str) -> None:
    with _nothing_may_execute():
        plan, problems, _ = PLANNER.read_answer(text, "stop", "do it", SCENE)
    assert plan is None or isinstance(plan, Plan)
    assert isinstance(problems, list) and all(isinstance(p, str) and p for p in problems)
    assert plan is not None or problems  # no plan without a reason


@SETTINGS
@given(plan_like)
def test_generated_json_answers_never_crash_the_parser_or_validator(data):
    _read(json.dumps(data, allow_nan=True))


@SETTINGS
@given(code_answer)
def test_generated_code_answers_never_crash_and_never_run(text):
    _read(text)


def test_the_fuzzed_payloads_left_no_trace():
    import os

    assert not os.path.exists("/tmp/llmhrc_fuzz_pwned")


SKILL_PLANNER = Planner(_NoModel(), LEARNED, mode="skills")
skill_item = st.fixed_dictionaries(
    {"template": st.sampled_from(["put", "open", "close", "power_on", "warm_up", "roast", "clean_table", "fly"])},
    optional={k: scalars for k in ("object", "destination", "appliance", "x")},
)
skill_answer = st.fixed_dictionaries({"skills": st.lists(skill_item | json_any, max_size=4)}) | json_any


@settings(max_examples=2000, deadline=None, database=None, suppress_health_check=list(HealthCheck))
@given(skill_answer)
def test_generated_skill_mode_answers_never_crash(data):
    with _nothing_may_execute():
        plan, problems, _ = SKILL_PLANNER.read_answer(json.dumps(data, allow_nan=True), "stop", "do it", SCENE)
    assert plan is not None or problems
