"""The paper's Pythonic code for plans: a view for people, and a whitelist parser for what an LLM writes.

The parser walks the AST and accepts only: calls of known motion functions whose
arguments are literals or names; ``sub_tasks = ["…", …]``; ``def <sub_task>():`` blocks
of such calls; and ``for sub_task in sub_tasks: execute(sub_task)``. Anything else is a
``PlanParseError`` naming the line. Nothing is ever passed to ``exec`` or ``eval``.
"""

from __future__ import annotations

import ast
import re
import warnings
from collections.abc import Iterable

from llmhrc.core import LlmhrcError, MotionCall, Plan, SubTask
from llmhrc.core.plan import literal_arg


class PlanParseError(LlmhrcError, ValueError):
    """Code from an LLM that is not a plan the whitelist accepts."""


_HYPHENATED = re.compile(r"\b([A-Za-z_]\w*)-([A-Za-z_]\w*)\b")
_ALTERNATIVES = re.compile(r"\b([A-Za-z_]\w*)/([A-Za-z_]\w*)\b")


def normalise_code(text: str) -> str:
    """Make the paper's listings valid Python: ``sub-tasks`` → ``sub_tasks``,
    ``object2_above/inside`` → ``object2_above``; code fences and LaTeX escapes removed."""
    text = re.sub(r"^\s*```\w*\s*$", "", text, flags=re.MULTILINE)
    text = text.replace("\\_", "_").replace("\\textquotesingle", "'").replace("’", "'").replace("‘", "'")
    out = []
    for line in text.splitlines():
        code, hash_, comment = line.partition("#")
        # leave string literals alone: only rewrite outside quotes
        parts = re.split(r"('[^']*'|\"[^\"]*\")", code)
        for i in range(0, len(parts), 2):
            prev = None
            while prev != parts[i]:
                prev = parts[i]
                parts[i] = _HYPHENATED.sub(r"\1_\2", parts[i])
            parts[i] = _ALTERNATIVES.sub(r"\1", parts[i])
        out.append("".join(parts) + hash_ + comment)
    return "\n".join(out)


def _arg(node: ast.expr, line: int) -> str | float | int:
    value = literal_arg(node)
    if value is None:
        raise PlanParseError(f"line {line}: arguments must be names or literals, not {ast.unparse(node)!r}")
    return value


def _call(node: ast.stmt, functions: set[str]) -> MotionCall | None:
    if not (isinstance(node, ast.Expr) and isinstance(node.value, ast.Call)):
        return None
    call = node.value
    if not isinstance(call.func, ast.Name):
        raise PlanParseError(
            f"line {node.lineno}: only plain function calls are allowed, not {ast.unparse(call.func)!r}"
        )
    if call.func.id not in functions:
        raise PlanParseError(
            f"line {node.lineno}: unknown function {call.func.id!r}; known: {', '.join(sorted(functions))}"
        )
    if call.keywords:
        raise PlanParseError(f"line {node.lineno}: keyword arguments are not allowed in {call.func.id}()")
    return MotionCall(call.func.id, tuple(_arg(a, node.lineno) for a in call.args))


def parse_code(text: str, functions: Iterable[str], *, command: str = "") -> Plan:
    """Parse the paper's Pythonic plan code into a typed ``Plan``.

    Args:
        text: code as an LLM (or the paper) wrote it; normalised first.
        functions: the motion function names that may be called.
        command: the user's command, the name of a short-horizon plan's only sub-task.
    """
    fns = set(functions)
    source = normalise_code(text)
    try:
        with warnings.catch_warnings():  # odd literals in model output are not the user's problem
            warnings.simplefilter("ignore", SyntaxWarning)
            warnings.simplefilter("ignore", DeprecationWarning)  # invalid escapes in string literals
            tree = ast.parse(source)
    except SyntaxError as e:
        raise PlanParseError(f"line {e.lineno}: not valid Python after normalising: {e.msg}") from None
    top: list[MotionCall] = []
    listed: list[str] = []
    blocks: dict[str, list[MotionCall]] = {}
    for node in tree.body:
        if (c := _call(node, fns)) is not None:
            top.append(c)
        elif isinstance(node, ast.Assign) and [ast.unparse(t) for t in node.targets] == ["sub_tasks"]:
            if not (
                isinstance(node.value, ast.List)
                and all(isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.value.elts)
            ):
                raise PlanParseError(f"line {node.lineno}: sub_tasks must be a list of strings")
            listed = [e.value for e in node.value.elts]  # type: ignore[attr-defined]
        elif isinstance(node, ast.FunctionDef) and not node.args.args and not node.decorator_list:
            calls = []
            for stmt in node.body:
                if isinstance(stmt, ast.Pass):  # an empty sub-task: the validator rejects it with its name
                    continue
                c = _call(stmt, fns)
                if c is None:
                    raise PlanParseError(f"line {stmt.lineno}: a sub-task body may only call motion functions")
                calls.append(c)
            blocks[node.name] = calls
        elif isinstance(node, ast.For) and _is_execute_loop(node):
            continue
        else:
            raise PlanParseError(f"line {node.lineno}: {ast.unparse(node).splitlines()[0]!r} is not allowed in a plan")
    if listed:
        subtasks = []
        for desc in listed:
            key = _key(desc)
            calls = blocks.pop(key, None)
            subtasks.append(SubTask(desc, tuple(calls or ())))
        if blocks:
            raise PlanParseError(f"sub-task functions not listed in sub_tasks: {', '.join(blocks)}")
        if top:
            raise PlanParseError("motion calls outside any sub-task in a long-horizon plan")
        return Plan(tuple(subtasks))
    if blocks:
        subtasks = [SubTask(name.replace("_", " "), tuple(calls)) for name, calls in blocks.items()]
        if top:
            subtasks.insert(0, SubTask(command, tuple(top)))
        return Plan(tuple(subtasks))
    return Plan((SubTask(command, tuple(top)),))


def _is_execute_loop(node: ast.For) -> bool:
    return (
        isinstance(node.target, ast.Name)
        and isinstance(node.iter, ast.Name)
        and node.iter.id == "sub_tasks"
        and len(node.body) == 1
        and isinstance(node.body[0], ast.Expr)
        and isinstance(node.body[0].value, ast.Call)
        and isinstance(node.body[0].value.func, ast.Name)
        and node.body[0].value.func.id == "execute"
        and not node.orelse
    )


def _key(description: str) -> str:
    return re.sub(r"\W+", "_", description.strip().lower()).strip("_")


def _fmt(v: str | float | int) -> str:
    if isinstance(v, str):
        return v if re.fullmatch(r"[A-Za-z_]\w*", v) else repr(v)
    return f"{v:g}"


def to_code(plan: Plan) -> str:
    """The paper's Pythonic view of a plan (``parse_code`` reads it back to the same plan)."""
    if not plan.long_horizon:
        return "\n".join(f"{c.name}({', '.join(_fmt(a) for a in c.args)})" for c in plan.subtasks[0].calls) + "\n"
    lines = [
        "# Generate sub-tasks",
        "sub_tasks = [" + ", ".join(repr(st.description) for st in plan.subtasks) + "]",
        "",
    ]
    for st in plan.subtasks:
        lines.append(f"def {_key(st.description)}():")
        lines += [f"    {c.name}({', '.join(_fmt(a) for a in c.args)})" for c in st.calls] or ["    pass"]
        lines.append("")
    lines += ["# Execute the functions of the sub-task in order", "for sub_task in sub_tasks:", "    execute(sub_task)"]
    return "\n".join(lines) + "\n"
