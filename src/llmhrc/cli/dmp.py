"""``llmhrc dmp``: the DMP library of taught skills (list, show, plot, delete, rename, export, import)."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from llmhrc.cli.common import console, fail, out_console

if TYPE_CHECKING:
    from llmhrc.skills.dmp_library import DMPLibrary, StoredSkill


dmp_app = typer.Typer(
    help="The DMP library: skills taught by demonstration and the updated sub-task sequences.",
    no_args_is_help=True,
)

Library = Annotated[
    Path | None,
    typer.Option("--library", help="the library file (default: env LLMHRC_DMP_LIBRARY, [dmp] library in the "
    "config file, or LLMHRC_HOME/dmp_library.sqlite)"),
]  # fmt: skip
Name = Annotated[str, typer.Argument(help="the skill's name, e.g. open_oven_handle")]


def _open(library: Path | None, *, readonly: bool = False) -> DMPLibrary:
    """The library for a verb; the verbs that only read open it read-only (nothing is created or changed)."""
    from llmhrc.core.errors import LlmhrcError
    from llmhrc.skills.dmp_library import DMPLibrary

    try:
        return DMPLibrary.open(library, readonly=readonly)
    except LlmhrcError as e:
        raise fail(e) from None


def _load(lib: DMPLibrary, name: str) -> StoredSkill:
    from llmhrc.core.errors import LlmhrcError

    try:
        return lib.load(name)
    except LlmhrcError as e:
        raise fail(e) from None


def _rollout_error_mm(skill: StoredSkill) -> float:
    """Largest position gap (mm) between the DMP's rollout and the demonstration, on the demonstration's times."""
    import numpy as np

    out = skill.dmp.rollout()
    t = skill.demo.times - skill.demo.times[0]
    gap = [np.interp(t, out.times, out.positions[:, i]) - skill.demo.positions[:, i] for i in range(3)]
    return float(np.abs(np.stack(gap)).max() * 1000.0)


def _summary(skill: StoredSkill) -> dict[str, Any]:
    from llmhrc.core.goals import format_goal
    from llmhrc.skills.learned import skill_to_dict

    return {
        **skill_to_dict(skill.to_learned()),
        "effects_text": format_goal(skill.effects),
        "created": skill.created,
        "samples": skill.samples,
        "duration_s": round(float(skill.demo.times[-1] - skill.demo.times[0]), 4),
        "gripper": skill.demo.gripper is not None,
        "n_basis": skill.dmp.n_basis,
        "frame": {"position": list(skill.frame.position), "quaternion": list(skill.frame.quaternion)},
        "subtask": skill.subtask,
        "sequence": list(skill.sequence),
    }


@dmp_app.command("list")
def list_skills(
    library: Library = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON list on stdout")] = False,
) -> None:
    """List the taught skills."""
    from llmhrc.core.errors import LlmhrcError
    from llmhrc.core.goals import format_goal
    from llmhrc.skills.dmp_library import DMPLibrary, LibraryNotFoundError

    try:
        lib = DMPLibrary.open(library, readonly=True)
    except LibraryNotFoundError as e:  # nothing taught yet: an empty list, and no file made
        skills, path = [], e.path
    except LlmhrcError as e:
        raise fail(e) from None
    else:
        with lib:
            try:
                skills = lib.skills()
            except LlmhrcError as e:
                raise fail(e) from None
            path = lib.path
    if as_json:
        sys.stdout.write(json.dumps([_summary(s) for s in skills]) + "\n")
        return
    if not skills:
        console.print(f"no skills in {path} yet: teach one, or `llmhrc dmp import` an export")
        return
    t = Table("name", "target", "effects", "created (UTC)", "samples", title=str(path))
    for s in skills:
        t.add_row(s.name, s.target, format_goal(s.effects), s.created[:16].replace("T", " "), str(s.samples))
    out_console.print(t)


@dmp_app.command("show")
def show(
    name: Name,
    library: Library = None,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object on stdout")] = False,
) -> None:
    """Show one skill: what it is for, its demonstration and DMP, and its sub-task's updated sequence."""
    with _open(library, readonly=True) as lib:
        skill = _load(lib, name)
    info = _summary(skill)
    info["rollout_error_mm"] = round(_rollout_error_mm(skill), 3)
    if as_json:
        info.pop("effects_text")
        sys.stdout.write(json.dumps(info) + "\n")
        return
    t = Table("", "", show_header=False, title=skill.name)
    frame = info["frame"]
    rows = [
        ("description", skill.description),
        ("target", skill.target),
        ("effects", info["effects_text"]),
        ("grasps", "yes" if skill.grasps else "no"),
        ("created", skill.created),
        (
            "demonstration",
            f"{skill.samples} samples over {info['duration_s']:.2f} s, gripper: {'yes' if info['gripper'] else 'no'}",
        ),
        ("DMP", f"{skill.dmp.n_basis} basis functions; rollout within {info['rollout_error_mm']:.2f} mm of the demo"),
        ("target frame", f"position {_numbers(frame['position'])}, quaternion {_numbers(frame['quaternion'])}"),
        ("sub-task", skill.subtask or "(none)"),
    ]
    for key, value in rows:
        t.add_row(key, value)
    out_console.print(t)
    if skill.sequence:
        out_console.print("updated sequence:")
        for i, call in enumerate(skill.sequence, 1):
            out_console.print(f"  {i}. {call}", highlight=False)
    else:
        out_console.print("updated sequence: (none stored)")


def _numbers(values: list[float]) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in values) + ")"


@dmp_app.command("plot")
def plot(
    name: Name,
    library: Library = None,
    out: Annotated[Path | None, typer.Option(help="PNG to write (default: NAME.png here)")] = None,
    renderer: Annotated[
        str, typer.Option(help="auto (matplotlib if installed, else Pillow), matplotlib or pillow")
    ] = "auto",
) -> None:
    """Plot the demonstration against the DMP's rollout: x, y, z and the gripper over time, as a PNG."""
    if renderer not in ("auto", "matplotlib", "pillow"):
        raise fail(ValueError(f"--renderer must be auto, matplotlib or pillow, not {renderer!r}"))
    with _open(library, readonly=True) as lib:
        skill = _load(lib, name)
    dest = out or Path(f"{skill.name}.png")
    from llmhrc.skills.plot import plot_skill

    try:
        used = plot_skill(skill, dest, renderer)
    except (OSError, ImportError) as e:
        raise fail(ValueError(f"cannot write the plot {dest}: {e}")) from None
    console.print(f"wrote {dest.resolve()} (demonstration vs DMP rollout, drawn with {used})", highlight=False)


@dmp_app.command("delete")
def delete(
    name: Name,
    library: Library = None,
    yes: Annotated[bool, typer.Option("--yes", "-y", help="do not ask for confirmation")] = False,
) -> None:
    """Delete a skill (and the stored sub-task sequences that call it)."""
    from llmhrc.core.errors import LlmhrcError

    with _open(library) as lib:
        try:
            if name not in lib:
                raise fail(_unknown(lib, name))
            if not yes:
                if not sys.stdin.isatty():
                    raise fail(ValueError(f"deleting {name!r} needs a confirmation: run it again with --yes"))
                typer.confirm(f"delete skill {name!r} from {lib.path}?", abort=True)
            dropped = lib.delete(name)
        except LlmhrcError as e:
            raise fail(e) from None
    console.print(f"deleted {name}", highlight=False)
    for subtask in dropped:
        console.print(f"  dropped the stored sequence of sub-task {subtask!r}, which called it", highlight=False)


def _unknown(lib: DMPLibrary, name: str) -> Exception:
    from llmhrc.skills.dmp_library import UnknownSkillError

    return UnknownSkillError(name, lib.names(), lib.path)


@dmp_app.command("rename")
def rename(
    old: Annotated[str, typer.Argument(help="the skill's current name")],
    new: Annotated[str, typer.Argument(help="its new name ([a-z][a-z0-9_]*)")],
    library: Library = None,
) -> None:
    """Rename a skill; the stored sequences that call it are updated too."""
    from llmhrc.core.errors import LlmhrcError

    with _open(library) as lib:
        try:
            lib.rename(old, new)
        except LlmhrcError as e:
            raise fail(e) from None
    console.print(f"renamed {old} to {new}", highlight=False)


@dmp_app.command("export")
def export(
    folder: Annotated[Path, typer.Argument(help="folder for one <name>.json per skill")],
    library: Library = None,
) -> None:
    """Export every skill, DMP and demonstration included, as JSON files."""
    from llmhrc.core.errors import LlmhrcError

    with _open(library, readonly=True) as lib:
        try:
            written = lib.export(folder)
        except LlmhrcError as e:
            raise fail(e) from None
    console.print(f"exported {len(written)} skill(s) to {folder.resolve()}", highlight=False)


@dmp_app.command("import")
def import_(
    paths: Annotated[list[Path], typer.Argument(help="exported <name>.json files, or folders of them")],
    library: Library = None,
    replace: Annotated[bool, typer.Option("--replace", help="overwrite skills of the same name")] = False,
) -> None:
    """Import exported skills; a malformed file or a name clash imports nothing."""
    from llmhrc.core.errors import LlmhrcError

    with _open(library) as lib:
        try:
            names = lib.import_(paths, replace=replace)
        except LlmhrcError as e:
            raise fail(e) from None
        path = lib.path
    console.print(f"imported {len(names)} skill(s) into {path}: {', '.join(names)}", highlight=False)
