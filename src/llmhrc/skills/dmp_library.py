"""The DMP library: taught skills and the updated sub-task sequences, in one SQLite file.

Each skill keeps what the planner needs (name, description, target, effects, grasps), the fitted
:class:`~llmhrc.dmp.CartesianDMP`, the raw demonstration in the target's frame (so the skill can be
refitted or plotted), the target's world pose at teaching time, and the sub-task it was taught for.
Each sub-task keeps its motion sequence after the paper's Replace / Delete edits, e.g.
``move_to_position(oven_handle)`` → ``dmp_publish(open_oven_handle)``; the latest save for a sub-task
wins.

The file: ``DMPLibrary.open(path)``, else ``LLMHRC_DMP_LIBRARY``, else ``[dmp] library`` in the
configuration file, else ``LLMHRC_HOME/dmp_library.sqlite``. It runs in WAL mode and every write is
one transaction, so a process killed mid-save leaves the skills saved before intact and no partial
skill. ``PRAGMA user_version`` is the schema version; :data:`MIGRATIONS` bring older files forward.
A file that is not a library, or one from a newer llmhrc, is never modified.

Any number of processes may use one file at once (``llmhrc serve`` saving while ``llmhrc dmp list``
reads). That holds only while nothing in a process with a connection opens and closes the file
outside SQLite: closing any descriptor of a file drops every POSIX lock the process holds on it, and
another process may then checkpoint and delete the write-ahead log under a live connection (SQLite's
"How To Corrupt An SQLite Database File", 2.2). So this module never ``open()``s the library file; it
only ``stat()``s it, and copies go through SQLite's backup API (:meth:`DMPLibrary.copy_to`).
``DMPLibrary.open(path, readonly=True)`` reads without creating or changing anything.

Every stored field is bounded (:data:`MAX_NAME_LENGTH` and the other limits below, and the DMP's own
in :mod:`llmhrc.dmp.discrete`), on save, on import and again when a row is read back, so a crafted file
can neither allocate without bound nor name a path outside a folder.
"""

from __future__ import annotations

import io
import json
import os
import re
import sqlite3
import urllib.parse
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from llmhrc.core.config import setting
from llmhrc.core.errors import LlmhrcError
from llmhrc.core.geometry import Pose
from llmhrc.core.goals import Goal, parse_goal
from llmhrc.core.jsonsafe import JSONInputError
from llmhrc.core.jsonsafe import loads as json_loads
from llmhrc.core.paths import data_home
from llmhrc.core.plan import CallSyntaxError, parse_call
from llmhrc.core.text import bad_character
from llmhrc.dmp import CartesianDMP, PoseTrajectory
from llmhrc.dmp.discrete import MAX_SAMPLES
from llmhrc.skills.learned import LearnedSkill

ENV_VAR = "LLMHRC_DMP_LIBRARY"
DEFAULT_FILE = "dmp_library.sqlite"
EXPORT_FORMAT = "llmhrc-dmp-skill"
EXPORT_VERSION = 1
NAME_PATTERN = re.compile(r"[a-z][a-z0-9_]*")  # used with fullmatch: "$" would let a trailing newline in
MAX_NAME_LENGTH = 64  # a skill's or a target's name; it becomes a file name on export
MAX_DESCRIPTION_LENGTH = 500
MAX_SUBTASK_LENGTH = 200
MAX_SEQUENCE_CALLS = 64
MAX_EXPORT_BYTES = 48 * 2**20  # one exported skill file (a demonstration of MAX_SAMPLES rows is ~20 MB)
MIN_DATABASE_BYTES = 512  # SQLite's smallest page: a shorter file that is not empty is not a database

# MIGRATIONS[i] takes a file from schema version i to i + 1, as single statements run in one
# transaction (not executescript, which commits on its own). Append version 2 here; never edit one.
MIGRATIONS: list[tuple[str, ...]] = [
    (
        """CREATE TABLE skills (
            name TEXT PRIMARY KEY,
            description TEXT NOT NULL,
            target TEXT NOT NULL,
            effects TEXT NOT NULL,      -- JSON list of predicate strings, e.g. ["door_open(oven)"]
            grasps INTEGER NOT NULL,    -- 0 / 1
            dmp TEXT NOT NULL,          -- JSON of CartesianDMP.to_dict()
            demo BLOB NOT NULL,         -- .npy of an (n, 8|9) float64 array: t x y z qw qx qy qz [gripper]
            frame TEXT NOT NULL,        -- JSON [x, y, z, qw, qx, qy, qz]: the target's world pose when taught
            created TEXT NOT NULL,      -- UTC ISO 8601
            subtask TEXT NOT NULL       -- the sub-task it was taught for ('' if none)
        )""",
        """CREATE TABLE sequences (
            subtask_key TEXT PRIMARY KEY,  -- the sub-task description, lower case, single spaces
            subtask TEXT NOT NULL,
            calls TEXT NOT NULL,           -- JSON list of call strings, e.g. ["dmp_publish(open_oven_handle)"]
            updated TEXT NOT NULL          -- UTC ISO 8601 of the save that wrote it
        )""",
        "CREATE INDEX skills_subtask ON skills (subtask)",
    ),
]
SCHEMA_VERSION = len(MIGRATIONS)
TABLES: dict[str, tuple[str, ...]] = {
    "skills": (
        "name",
        "description",
        "target",
        "effects",
        "grasps",
        "dmp",
        "demo",
        "frame",
        "created",
        "subtask",
    ),
    "sequences": ("subtask_key", "subtask", "calls", "updated"),
}
_SKILL_COLUMNS = ", ".join(TABLES["skills"])
BUSY_TIMEOUT_S = 10.0  # how long a write waits for another process's transaction


class DMPLibraryError(LlmhrcError):
    """The DMP library file or one of its skills cannot be used."""


class LibraryNotFoundError(DMPLibraryError):
    """No library file at the path (reading never creates one)."""

    def __init__(self, path: Path) -> None:
        self.path = path
        super().__init__(
            f"there is no DMP library at {path} yet: teach a skill (`llmhrc teach open_oven`) or import an export "
            "(`llmhrc dmp import DIR`) to start one"
        )


class DMPLibraryReadOnlyError(DMPLibraryError):
    """The file may be read but not written."""

    def __init__(self, path: Path, why: str) -> None:
        self.path = path
        super().__init__(
            f"the DMP library {path} is read-only ({why}): its skills can be listed, shown, plotted, exported and "
            f"used, but saving, deleting, renaming and importing need write access to it and its folder; make them "
            f"writable, or give --library a copy"
        )


class UnknownSkillError(DMPLibraryError, KeyError):
    """No skill of that name in the library."""

    def __init__(self, name: str, known: Iterable[str], path: Path) -> None:
        self.name = name
        self.known = sorted(known)
        listed = ", ".join(self.known) or "none yet"
        super().__init__(f"no skill {name!r} in the DMP library {path}; it has: {listed} (see `llmhrc dmp list`)")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


def now_utc() -> str:
    """The current UTC time as ISO 8601 to the second, e.g. ``2024-05-01T12:00:00+00:00``."""
    return datetime.now(UTC).isoformat(timespec="seconds")


def subtask_key(subtask: str) -> str:
    """The lookup key of a sub-task description: lower case, runs of white space made one space."""
    return " ".join(subtask.lower().split())


def _shown(value: object, limit: int = 40) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 5] + "…" + text[-4:]


def check_name(name: str, what: str = "skill name") -> str:
    """``name`` if it is a valid skill (or target) name: ``[a-z][a-z0-9_]*``, at most 64 characters."""
    if not isinstance(name, str):
        raise DMPLibraryError(f"the {what} must be a string; got {_shown(name)}")
    if len(name) > MAX_NAME_LENGTH:
        raise DMPLibraryError(
            f"the {what} {_shown(name)} is {len(name)} characters long; at most {MAX_NAME_LENGTH} are allowed"
        )
    if not NAME_PATTERN.fullmatch(name):
        raise DMPLibraryError(
            f"invalid {what} {_shown(name)}: use lower-case letters, digits and underscores, starting with a letter "
            "(action + target, e.g. open_oven_handle)"
        )
    return name


def repeated_names(names: Iterable[str]) -> list[str]:
    """The names that occur more than once in ``names``, sorted (two skills saved together must differ)."""
    return sorted(n for n, count in Counter(names).items() if count > 1)


def check_text(value: object, what: str, limit: int) -> str:
    """``value`` if it is a string of at most ``limit`` characters without control characters."""
    if not isinstance(value, str):
        raise DMPLibraryError(f"{what} must be a string; got {_shown(value)}")
    if len(value) > limit:
        raise DMPLibraryError(f"{what} is {len(value)} characters long; at most {limit} are allowed")
    bad = bad_character(value)
    if bad is not None:
        raise DMPLibraryError(f"{what} contains the control character U+{ord(bad):04X}; use plain text")
    return value


@dataclass(frozen=True)
class StoredSkill:
    """One taught skill as the library stores it.

    Attributes:
        name: action + target, e.g. ``open_oven_handle``.
        description: what it does, for the planner's prompt.
        target: the object the demonstration is relative to (``oven_handle``).
        dmp: the fitted DMP, in the target's frame.
        demo: the raw demonstration in the target's frame (times, positions, quaternions, gripper).
        frame: the target's world pose when the skill was taught.
        effects: what holds after it (the sub-task's goal; empty for an approach segment).
        grasps: the hand ends closed on ``target``.
        subtask: the description of the sub-task it was taught for ('' if none).
        sequence: that sub-task's motion sequence after the edit, as call strings
            (on load: the sub-task's current sequence, which a later save may have updated).
        created: when it was taught, UTC ISO 8601.
    """

    name: str
    description: str
    target: str
    dmp: CartesianDMP
    demo: PoseTrajectory
    frame: Pose
    effects: Goal = ()
    grasps: bool = False
    subtask: str = ""
    sequence: tuple[str, ...] = ()
    created: str = field(default_factory=now_utc)

    @property
    def samples(self) -> int:
        """Number of samples in the demonstration."""
        return len(self.demo.times)

    def to_learned(self) -> LearnedSkill:
        """What the planner needs to know of this skill."""
        return LearnedSkill(self.name, self.description, self.target, tuple(self.effects), self.grasps)

    def to_json_dict(self) -> dict[str, Any]:
        """Everything, JSON-safe (the export format; :func:`skill_from_json_dict` reads it back)."""
        demo = self.demo
        return {
            "format": EXPORT_FORMAT,
            "version": EXPORT_VERSION,
            "name": self.name,
            "description": self.description,
            "target": self.target,
            "effects": [str(p) for p in self.effects],
            "grasps": self.grasps,
            "subtask": self.subtask,
            "sequence": list(self.sequence),
            "created": self.created,
            "frame": {"position": list(self.frame.position), "quaternion": list(self.frame.quaternion)},
            "demo": {
                "times": np.asarray(demo.times, float).tolist(),
                "positions": np.asarray(demo.positions, float).tolist(),
                "quaternions": np.asarray(demo.quaternions, float).tolist(),
                "gripper": None if demo.gripper is None else np.asarray(demo.gripper, float).tolist(),
            },
            "dmp": self.dmp.to_dict(),
        }


# --- validation and (de)serialisation of the parts ------------------------------------------------


def _check_skill(skill: StoredSkill) -> StoredSkill:
    """``skill`` with its demo and frame as clean float arrays and ``created`` normalised, or a DMPLibraryError."""
    check_name(skill.name)
    what = f"skill {skill.name!r}"
    check_text(skill.description, f"{what}: the description", MAX_DESCRIPTION_LENGTH)
    check_text(skill.subtask, f"{what}: the sub-task", MAX_SUBTASK_LENGTH)
    if not skill.target:
        raise DMPLibraryError(f"{what}: give the target object the demonstration is relative to (e.g. oven_handle)")
    check_name(skill.target, f"target of {what}")
    try:
        _dmp_from_json(skill.dmp.to_dict())  # the stored form within the DMP's bounds, as a reader will see it
    except (AttributeError, ValueError) as e:
        raise DMPLibraryError(f"{what}: dmp must be a fitted CartesianDMP ({e})") from None
    demo = _check_demo(skill.demo, what)
    frame = _check_frame(skill.frame, what)
    effects = _check_effects(skill.effects, what)
    sequence = _check_sequence(skill.sequence, what)
    return StoredSkill(
        name=skill.name,
        description=skill.description,
        target=skill.target,
        dmp=skill.dmp,
        demo=demo,
        frame=frame,
        effects=effects,
        grasps=bool(skill.grasps),
        subtask=skill.subtask,
        sequence=sequence,
        created=_check_created(skill.created, what),
    )


def _check_demo(demo: Any, what: str) -> PoseTrajectory:
    try:
        t = np.asarray(demo.times, dtype=float)
        n = len(t)
        pos = np.asarray(demo.positions, dtype=float)
        quat = np.asarray(demo.quaternions, dtype=float)
        grip = None if demo.gripper is None else np.asarray(demo.gripper, dtype=float)
    except (AttributeError, TypeError, ValueError, OverflowError) as e:
        raise DMPLibraryError(f"{what}: demo must be a PoseTrajectory of numbers ({e})") from None
    if n > MAX_SAMPLES:
        raise DMPLibraryError(f"{what}: the demo has {n} samples; at most {MAX_SAMPLES} are allowed")
    if t.ndim != 1 or n < 2 or pos.shape != (n, 3) or quat.shape != (n, 4) or (grip is not None and grip.shape != (n,)):
        raise DMPLibraryError(
            f"{what}: demo must have times (n,), positions (n, 3), quaternions (n, 4) and gripper (n,) or none, "
            f"n >= 2; got {t.shape}, {pos.shape}, {quat.shape}, {None if grip is None else grip.shape}"
        )
    parts = [t, pos, quat] + ([] if grip is None else [grip])
    if not all(np.isfinite(p).all() for p in parts):
        raise DMPLibraryError(f"{what}: demo contains NaN or infinite values; clean the recording before saving")
    return PoseTrajectory(t, pos, quat, grip)


def _check_frame(frame: Any, what: str) -> Pose:
    try:
        if hasattr(frame, "position") and hasattr(frame, "quaternion"):
            p = np.asarray(frame.position, dtype=float).reshape(-1)
            q = np.asarray(frame.quaternion, dtype=float).reshape(-1)
        else:  # 7 numbers x y z qw qx qy qz
            arr = np.asarray(frame, dtype=float).reshape(-1)
            p, q = arr[:3], arr[3:]
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise DMPLibraryError(f"{what}: frame must be a Pose (position, quaternion w x y z); got {frame!r}") from None
    if p.shape != (3,) or q.shape != (4,) or not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise DMPLibraryError(f"{what}: frame needs a position of 3 and a quaternion of 4 finite numbers")
    if abs(float(np.linalg.norm(q)) - 1.0) > 1e-6:
        raise DMPLibraryError(f"{what}: the frame's quaternion must be a unit quaternion (w, x, y, z); got {q}")
    return Pose(tuple(float(v) for v in p), tuple(float(v) for v in q))  # type: ignore[arg-type]


def _check_effects(effects: Any, what: str) -> Goal:
    try:
        return parse_goal([str(p) for p in effects])
    except (TypeError, ValueError) as e:
        raise DMPLibraryError(f"{what}: bad effects {effects!r}: {e}") from None


def _check_sequence(sequence: Any, what: str) -> tuple[str, ...]:
    if isinstance(sequence, str) or not isinstance(sequence, Iterable):
        raise DMPLibraryError(f"{what}: sequence must be a list of call strings like dmp_publish(open_oven_handle)")
    out = tuple(sequence)
    if len(out) > MAX_SEQUENCE_CALLS:
        raise DMPLibraryError(f"{what}: the sequence has {len(out)} calls; at most {MAX_SEQUENCE_CALLS} are allowed")
    for call in out:
        try:
            parse_call(call)
        except CallSyntaxError as e:
            raise DMPLibraryError(f"{what}: in the sequence, {e}") from None
    return tuple(c.strip() for c in out)


def _check_created(created: Any, what: str) -> str:
    try:
        if not isinstance(created, str) or len(created) > 40:
            raise ValueError
        when = datetime.fromisoformat(created)
    except ValueError:
        raise DMPLibraryError(f"{what}: created must be an ISO 8601 time; got {created!r}") from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=UTC)
    return when.astimezone(UTC).isoformat(timespec="seconds")


def _demo_to_npy(demo: PoseTrajectory) -> bytes:
    cols = [demo.times[:, None], demo.positions, demo.quaternions]
    if demo.gripper is not None:
        cols.append(demo.gripper[:, None])
    buf = io.BytesIO()
    np.save(buf, np.hstack(cols).astype("<f8"), allow_pickle=False)
    return buf.getvalue()


def _demo_from_npy(data: bytes) -> PoseTrajectory:
    buf = io.BytesIO(data)
    fmt = np.lib.format
    version = fmt.read_magic(buf)
    header = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}.get(version)
    if header is None:
        raise ValueError(f"unknown .npy version {version}")
    shape, fortran, dtype = header(buf)  # the header only: nothing is allocated before the checks
    if len(shape) != 2 or shape[1] not in (8, 9) or not 2 <= shape[0] <= MAX_SAMPLES or dtype != np.dtype("<f8"):
        raise ValueError(f"expected an (n, 8|9) float64 array with 2 <= n <= {MAX_SAMPLES}, got {shape} {dtype}")
    if len(data) - buf.tell() != shape[0] * shape[1] * 8:
        raise ValueError("the array's data is not as long as its header says")
    buf.seek(0)
    arr = np.load(buf, allow_pickle=False)
    if fortran:
        arr = np.ascontiguousarray(arr)
    return PoseTrajectory(arr[:, 0], arr[:, 1:4], arr[:, 4:8], arr[:, 8] if arr.shape[1] == 9 else None)


def _dmp_from_json(text: str | Mapping[str, Any]) -> CartesianDMP:
    data = json_loads(text, what="the DMP") if isinstance(text, str) else text
    if not isinstance(data, Mapping) or data.get("type", "cartesian_dmp") != "cartesian_dmp":
        raise ValueError("not a cartesian_dmp dict")
    return CartesianDMP.from_dict(data)


def skill_from_json_dict(data: Any, source: str = "the data") -> StoredSkill:
    """A skill from :meth:`StoredSkill.to_json_dict`'s output; DMPLibraryError naming ``source`` if malformed."""
    if not isinstance(data, Mapping) or data.get("format") != EXPORT_FORMAT:
        raise DMPLibraryError(f'{source} is not an exported llmhrc skill (it needs "format": {EXPORT_FORMAT!r})')
    version = data.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version > EXPORT_VERSION:
        raise DMPLibraryError(
            f"{source} is skill export version {_shown(version)}; this llmhrc reads up to {EXPORT_VERSION}: "
            "upgrade llmhrc"
        )
    try:
        check_name(data.get("name"))
    except DMPLibraryError as e:
        raise DMPLibraryError(f"{source}: {e}") from None
    try:
        demo, frame = data["demo"], data["frame"]
        grip = demo.get("gripper")
        skill = StoredSkill(
            name=data["name"],
            description=data.get("description", ""),
            target=data["target"],
            dmp=_dmp_from_json(data["dmp"]),
            demo=PoseTrajectory(
                np.asarray(demo["times"], float),
                np.asarray(demo["positions"], float),
                np.asarray(demo["quaternions"], float),
                None if grip is None else np.asarray(grip, float),
            ),
            frame=Pose(tuple(frame["position"]), tuple(frame["quaternion"])),
            effects=tuple(data.get("effects", ())),
            grasps=data.get("grasps", False),
            subtask=data.get("subtask", ""),
            sequence=tuple(data.get("sequence", ())),
            created=data.get("created") or now_utc(),
        )
    except KeyError as e:
        raise DMPLibraryError(
            f"{source}: missing {e.args[0]!r}; re-export the skill with `llmhrc dmp export`"
        ) from None
    except (AttributeError, TypeError, ValueError, OverflowError) as e:
        raise DMPLibraryError(f"{source}: malformed skill: {e}") from None
    if not isinstance(skill.grasps, bool):
        raise DMPLibraryError(f"{source}: 'grasps' must be true or false; got {skill.grasps!r}")
    try:
        return _check_skill(skill)
    except DMPLibraryError as e:
        raise DMPLibraryError(f"{source}: {e}") from None


def read_skill_file(path: str | Path) -> StoredSkill:
    """A skill from an exported ``<name>.json`` file; DMPLibraryError naming the file if it is unreadable."""
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > MAX_EXPORT_BYTES:
            raise DMPLibraryError(
                f"cannot read the skill file {p}: it is {size} bytes, more than the {MAX_EXPORT_BYTES} an exported "
                "skill can be"
            )
        data = json_loads(p.read_bytes(), what=f"the skill file {p}")
    except OSError as e:
        raise DMPLibraryError(f"cannot read the skill file {p}: {e.strerror or e}") from None
    except JSONInputError as e:
        raise DMPLibraryError(str(e)) from None
    return skill_from_json_dict(data, str(p))


def _rename_calls(calls: Iterable[str], old: str, new: str) -> list[str]:
    pattern = re.compile(rf"^dmp_publish\(\s*([\"']?){re.escape(old)}\1\s*\)$")
    return [f"dmp_publish({new})" if pattern.match(c) else c for c in calls]


def _shell_word(text: str) -> str:
    text = str(text)
    return text if NAME_PATTERN.fullmatch(text) else "'" + text.replace("'", "'\\''") + "'"


def _stored_calls(text: str) -> list[str]:
    try:
        calls = json_loads(text, what="a stored sequence")
    except JSONInputError:
        return []  # a damaged sequence names no skill; reading it reports the damage
    return [c for c in calls if isinstance(c, str)] if isinstance(calls, list) else []


def _calls_skill(calls: Iterable[str], name: str) -> bool:
    return _rename_calls(calls, name, "\x00") != list(calls)


def default_path() -> Path:
    """The library file when none is given: ``LLMHRC_DMP_LIBRARY``, ``[dmp] library``, or the data folder's."""
    configured = setting("dmp", "library", ENV_VAR, None)
    return Path(str(configured)).expanduser() if configured else data_home() / DEFAULT_FILE


# --- the library ----------------------------------------------------------------------------------


class DMPLibrary:
    """Taught skills in one SQLite file; open with :meth:`open`, close with :meth:`close` or ``with``."""

    def __init__(self, path: Path, conn: sqlite3.Connection, readonly: bool = False) -> None:
        self.path = path
        self.readonly = readonly
        self._conn = conn

    # opening -----------------------------------------------------------------------------------

    @classmethod
    def open(cls, path: str | Path | None = None, *, readonly: bool = False, any_thread: bool = False) -> DMPLibrary:
        """Open the library at ``path`` (default: :func:`default_path`).

        For writing (the default) a missing file is created, with its folder. ``readonly`` opens an existing
        file without creating or changing anything (a missing one is a :class:`LibraryNotFoundError`), and
        also works on a file this user may not write. ``any_thread``: the connection may be used from other
        threads than this one, one at a time (the caller serialises them, as the Session does).
        """
        p = (Path(path).expanduser() if path is not None else default_path()).absolute()
        if p.is_dir():
            raise DMPLibraryError(f"the DMP library {p} is a folder; give the path of a .sqlite file")
        try:
            size: int | None = p.stat().st_size  # stat only: see the module docstring on open() and locks
        except FileNotFoundError:
            size = None
        except OSError as e:
            raise DMPLibraryError(f"cannot read the DMP library {p}: {e.strerror or e}") from None
        if size is not None and 0 < size < MIN_DATABASE_BYTES:
            raise _corrupt(p, "it is not an SQLite database")
        if readonly:
            if size is None:
                raise LibraryNotFoundError(p)
            return cls(p, _connect_readonly(p, any_thread), readonly=True)
        if size is not None and not _writable(p):
            raise DMPLibraryReadOnlyError(p, "this user may not write the file or its folder")
        if size is None:
            try:
                p.parent.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise DMPLibraryError(f"cannot create the folder of the DMP library {p}: {e.strerror or e}") from None
        try:
            conn = sqlite3.connect(p, isolation_level=None, timeout=BUSY_TIMEOUT_S, check_same_thread=not any_thread)
        except sqlite3.Error as e:
            raise DMPLibraryError(f"cannot open the DMP library {p}: {e}") from None
        try:
            with _guard(p):
                _inspect(conn, p)  # read-only: a foreign or newer file is left exactly as it is
                conn.execute("PRAGMA journal_mode=WAL")
                conn.execute("PRAGMA synchronous=NORMAL")
                if _migrate(conn):
                    _check_tables(conn, p)
        except BaseException:
            conn.close()
            raise
        return cls(p, conn)

    def close(self) -> None:
        """Close the file (idempotent)."""
        self._conn.close()

    def __enter__(self) -> DMPLibrary:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"DMPLibrary({str(self.path)!r})"

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One write transaction: all of it is committed, or none of it."""
        if self.readonly:
            raise DMPLibraryError(f"the DMP library {self.path} was opened read-only; open it for writing to change it")
        with _guard(self.path):
            self._conn.execute("BEGIN IMMEDIATE")
            try:
                yield self._conn
            except BaseException:
                with suppress(sqlite3.Error):
                    self._conn.execute("ROLLBACK")
                raise
            self._conn.execute("COMMIT")

    # reading -----------------------------------------------------------------------------------

    def names(self) -> list[str]:
        """The skills' names, sorted."""
        with _guard(self.path):
            return [r[0] for r in self._conn.execute("SELECT name FROM skills ORDER BY name")]

    def __contains__(self, name: object) -> bool:
        with _guard(self.path):
            return self._conn.execute("SELECT 1 FROM skills WHERE name = ?", (name,)).fetchone() is not None

    def __len__(self) -> int:
        with _guard(self.path):
            return int(self._conn.execute("SELECT count(*) FROM skills").fetchone()[0])

    def load(self, name: str) -> StoredSkill:
        """The skill called ``name``; :class:`UnknownSkillError` (a KeyError) listing the known names if none."""
        with _guard(self.path):
            row = self._conn.execute(f"SELECT {_SKILL_COLUMNS} FROM skills WHERE name = ?", (name,)).fetchone()
        if row is None:
            raise UnknownSkillError(name, self.names(), self.path)
        return self._from_row(row)

    def skills(self) -> list[StoredSkill]:
        """Every skill, by name."""
        with _guard(self.path):
            rows = self._conn.execute(f"SELECT {_SKILL_COLUMNS} FROM skills ORDER BY name").fetchall()
        return [self._from_row(r) for r in rows]

    def version(self) -> int:
        """A number that changes when another connection (another process) has changed the file since."""
        with _guard(self.path):
            return int(self._conn.execute("PRAGMA data_version").fetchone()[0])

    def learned(self) -> list[LearnedSkill]:
        """What the planner needs of every skill (no DMP is decoded)."""
        with _guard(self.path):
            rows = self._conn.execute(
                "SELECT name, description, target, effects, grasps FROM skills ORDER BY name"
            ).fetchall()
        out = []
        for name, description, target, effects, grasps in rows:
            self._check_row_names(name, target)
            try:
                goal = parse_goal(json_loads(effects, what="the effects"))
            except (TypeError, ValueError) as e:
                raise self._bad_row(name, "effects", e) from None
            out.append(LearnedSkill(name, description, target, goal, bool(grasps)))
        return out

    def sequence_for(self, subtask: str) -> tuple[str, ...] | None:
        """The updated motion sequence of ``subtask`` (matched ignoring case and spacing), or None."""
        with _guard(self.path):
            row = self._conn.execute(
                "SELECT calls FROM sequences WHERE subtask_key = ?", (subtask_key(subtask),)
            ).fetchone()
        if row is None:
            return None
        try:
            return tuple(json_loads(row[0], what="the sequence"))
        except (TypeError, ValueError) as e:
            raise DMPLibraryError(
                f"the DMP library {self.path} holds a malformed sequence for sub-task {subtask!r} ({e}); "
                "save the skill again or re-import it from an export"
            ) from None

    def sequences(self) -> dict[str, tuple[str, ...]]:
        """Every stored sub-task sequence, by sub-task description."""
        with _guard(self.path):
            rows = self._conn.execute("SELECT subtask, calls FROM sequences ORDER BY subtask_key").fetchall()
        try:
            return {s: tuple(json_loads(c, what=f"the sequence of {s!r}")) for s, c in rows}
        except (TypeError, ValueError) as e:
            raise DMPLibraryError(
                f"the DMP library {self.path} holds a malformed sequence ({e}); save the skill again or re-import it"
            ) from None

    def _bad_row(self, name: str, column: str, e: Exception) -> DMPLibraryError:
        return DMPLibraryError(
            f"skill {name!r} in the DMP library {self.path} has a malformed {column} ({e}); "
            f"delete it (`llmhrc dmp delete {name}`) and teach it again or import it from an export"
        )

    def copy_to(self, dest: str | Path) -> Path:
        """A consistent copy of the library at ``dest`` through SQLite's backup API (never a file copy)."""
        out = Path(dest).expanduser().absolute()
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            target = sqlite3.connect(out)
        except (OSError, sqlite3.Error) as e:
            raise DMPLibraryError(f"cannot write a copy of the DMP library to {out}: {e}") from None
        try:
            with _guard(self.path):
                self._conn.backup(target)
        finally:
            target.close()
        return out

    def _check_row_names(self, name: Any, target: Any) -> None:
        """A name read from the file is checked as one being saved would be: it becomes a file name on export."""
        for value, what in ((name, "name"), (target, "target")):
            try:
                check_name(value, f"skill {what}")
            except DMPLibraryError as e:
                raise DMPLibraryError(
                    f"the DMP library {self.path} holds a skill with an invalid {what} ({e}); nothing was read or "
                    f"written for it: rename it (`llmhrc dmp rename {_shell_word(name)} NEW`) or delete it"
                ) from None

    def _from_row(self, row: tuple[Any, ...]) -> StoredSkill:
        name, description, target, effects, grasps, dmp, demo, frame, created, subtask = row
        self._check_row_names(name, target)
        try:
            dmp_obj = _dmp_from_json(dmp)
        except (TypeError, ValueError) as e:
            raise self._bad_row(name, "dmp", e) from None
        try:
            demo_obj = _demo_from_npy(demo)
        except (TypeError, ValueError, OSError) as e:
            raise self._bad_row(name, "demo", e) from None
        try:
            f = [float(v) for v in json_loads(frame, what="the frame")]
            if len(f) != 7:
                raise ValueError(f"expected 7 numbers, got {len(f)}")
            frame_obj = Pose(tuple(f[:3]), tuple(f[3:]))  # type: ignore[arg-type]
        except (TypeError, ValueError) as e:
            raise self._bad_row(name, "frame", e) from None
        try:
            goal = parse_goal(json_loads(effects, what="the effects"))
        except (TypeError, ValueError) as e:
            raise self._bad_row(name, "effects", e) from None
        return StoredSkill(
            name=name,
            description=description,
            target=target,
            dmp=dmp_obj,
            demo=demo_obj,
            frame=frame_obj,
            effects=goal,
            grasps=bool(grasps),
            subtask=subtask,
            sequence=(self.sequence_for(subtask) or ()) if subtask else (),
            created=created,
        )

    # writing -----------------------------------------------------------------------------------

    def save(self, skill: StoredSkill, replace: bool = False) -> StoredSkill:
        """Store ``skill`` and its sub-task's sequence in one transaction; returns what was stored.

        Refuses a name already in the library unless ``replace``.
        """
        return self.save_all([skill], replace)[0]

    def save_all(self, skills: Iterable[StoredSkill], replace: bool = False) -> list[StoredSkill]:
        """Store several skills (a demonstration's segments) in one transaction: all of them, or none.

        Every skill is checked first; two with one name, or a name already in the library (unless
        ``replace``), store nothing.
        """
        clean = [_check_skill(s) for s in skills]
        twice = repeated_names([s.name for s in clean])
        if twice:
            raise DMPLibraryError(f"two skills to save are both named {', '.join(twice)}: give each its own name")
        with self._write() as conn:
            for s in clean:
                self._insert(conn, s, replace)
        return clean

    def _insert(self, conn: sqlite3.Connection, s: StoredSkill, replace: bool) -> None:
        if not replace and conn.execute("SELECT 1 FROM skills WHERE name = ?", (s.name,)).fetchone():
            raise DMPLibraryError(
                f"a skill {s.name!r} is already in the DMP library {self.path}: save with replace=True "
                f"(`--replace`) to overwrite it, or rename one (`llmhrc dmp rename {s.name} NEW`)"
            )
        frame = [*s.frame.position, *s.frame.quaternion]
        conn.execute(
            f"INSERT OR REPLACE INTO skills ({_SKILL_COLUMNS}) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (
                s.name,
                s.description,
                s.target,
                json.dumps([str(p) for p in s.effects]),
                int(s.grasps),
                json.dumps(s.dmp.to_dict()),
                _demo_to_npy(s.demo),
                json.dumps(frame),
                s.created,
                s.subtask,
            ),
        )
        if s.subtask:
            # the newer edit of a sub-task's sequence wins (an older skill re-imported does not undo it)
            conn.execute(
                "INSERT INTO sequences (subtask_key, subtask, calls, updated) VALUES (?, ?, ?, ?) "
                "ON CONFLICT (subtask_key) DO UPDATE SET subtask = excluded.subtask, calls = excluded.calls, "
                "updated = excluded.updated WHERE excluded.updated >= sequences.updated",
                (subtask_key(s.subtask), s.subtask, json.dumps(list(s.sequence)), s.created),
            )

    def delete(self, name: str) -> list[str]:
        """Remove skill ``name``; returns the sub-tasks whose stored sequences called it (those are dropped too,
        so the planner plans them afresh instead of calling a skill that is gone)."""
        with self._write() as conn:
            if not conn.execute("SELECT 1 FROM skills WHERE name = ?", (name,)).fetchone():
                known = [r[0] for r in conn.execute("SELECT name FROM skills")]
                raise UnknownSkillError(name, known, self.path)
            conn.execute("DELETE FROM skills WHERE name = ?", (name,))
            dropped = []
            for key, subtask, calls in conn.execute("SELECT subtask_key, subtask, calls FROM sequences").fetchall():
                if _calls_skill(_stored_calls(calls), name):
                    conn.execute("DELETE FROM sequences WHERE subtask_key = ?", (key,))
                    dropped.append(subtask)
        return dropped

    def rename(self, old: str, new: str) -> None:
        """Rename skill ``old`` to ``new`` and every ``dmp_publish(old)`` in the stored sequences."""
        check_name(new)
        with self._write() as conn:
            if not conn.execute("SELECT 1 FROM skills WHERE name = ?", (old,)).fetchone():
                known = [r[0] for r in conn.execute("SELECT name FROM skills")]
                raise UnknownSkillError(old, known, self.path)
            if old == new:
                return
            if conn.execute("SELECT 1 FROM skills WHERE name = ?", (new,)).fetchone():
                raise DMPLibraryError(
                    f"cannot rename {old!r} to {new!r}: a skill {new!r} is already in the DMP library {self.path}; "
                    "delete or rename that one first"
                )
            conn.execute("UPDATE skills SET name = ? WHERE name = ?", (new, old))
            for key, calls in conn.execute("SELECT subtask_key, calls FROM sequences").fetchall():
                before = _stored_calls(calls)
                after = _rename_calls(before, old, new)
                if after != before:
                    conn.execute("UPDATE sequences SET calls = ? WHERE subtask_key = ?", (json.dumps(after), key))

    # export and import -------------------------------------------------------------------------

    def export(self, folder: str | Path, names: Iterable[str] | None = None) -> list[Path]:
        """Write each skill (or those in ``names``) to ``folder/<name>.json``; returns the files written."""
        out = Path(folder).expanduser()
        chosen = [self.load(n) for n in names] if names is not None else self.skills()
        try:
            out.mkdir(parents=True, exist_ok=True)
            written = []
            for s in chosen:
                dest = out / f"{s.name}.json"
                tmp = dest.with_name(f".{dest.name}.tmp")
                tmp.write_text(json.dumps(s.to_json_dict()) + "\n", encoding="utf-8")
                tmp.replace(dest)  # a reader never sees half a file
                written.append(dest)
        except OSError as e:
            raise DMPLibraryError(f"cannot export the DMP library to {out}: {e}") from None
        return written

    def import_(self, paths: str | Path | Iterable[str | Path], replace: bool = False) -> list[str]:
        """Add the skills of exported ``.json`` files (a folder means its ``*.json``); returns their names.

        Every file is read and checked first and all are written in one transaction: a malformed file or a
        name already in the library (unless ``replace``) imports nothing.
        """
        files = _expand(paths)
        if not files:
            raise DMPLibraryError(f"no skill files to import in {paths}: give exported <name>.json files or a folder")
        skills = [read_skill_file(f) for f in files]
        seen: dict[str, Path] = {}
        for f, s in zip(files, skills):
            if s.name in seen:
                raise DMPLibraryError(f"{f} and {seen[s.name]} both hold skill {s.name!r}: import one of them")
            seen[s.name] = f
        with self._write() as conn:
            if not replace:
                clash = [
                    s.name for s in skills if conn.execute("SELECT 1 FROM skills WHERE name = ?", (s.name,)).fetchone()
                ]
                if clash:
                    raise DMPLibraryError(
                        f"the DMP library {self.path} already has {', '.join(clash)}; nothing imported: "
                        "use --replace to overwrite them, or rename them in the library first"
                    )
            for s in sorted(skills, key=lambda s: s.created):
                self._insert(conn, s, replace=True)
        return [s.name for s in skills]


def _expand(paths: str | Path | Iterable[str | Path]) -> list[Path]:
    items = [paths] if isinstance(paths, str | Path) else list(paths)
    out: list[Path] = []
    for item in items:
        p = Path(item).expanduser()
        if p.is_dir():
            out.extend(sorted(f for f in p.glob("*.json") if f.is_file()))
        elif p.is_file():
            out.append(p)
        else:
            raise DMPLibraryError(f"cannot import {p}: no such file or folder")
    return out


# --- opening, checking and migrating a file -------------------------------------------------------


def _corrupt(path: Path, why: str) -> DMPLibraryError:
    return DMPLibraryError(
        f"{path} is not a usable DMP library: {why}. It was left untouched: move it aside (or point "
        f"{ENV_VAR} / --library elsewhere) and start a new library, then `llmhrc dmp import` your skills "
        "from an export"
    )


@contextmanager
def _guard(path: Path) -> Iterator[None]:
    """SQLite errors as DMPLibraryErrors that name the file and say what to do."""
    try:
        yield
    except sqlite3.OperationalError as e:
        text = str(e)
        if "locked" in text or "busy" in text:
            raise DMPLibraryError(
                f"the DMP library {path} is busy (another llmhrc process is writing it): try again"
            ) from None
        if "readonly" in text or "read-only" in text:
            raise DMPLibraryReadOnlyError(path, text) from None
        if "unable to open" in text:
            raise DMPLibraryError(
                f"cannot open the DMP library {path} ({text}): check that the file and its folder may be read, and "
                f"that SQLite may create {path.name}-shm beside it"
            ) from None
        if "disk I/O" in text or "disk is full" in text:
            raise DMPLibraryError(
                f"cannot use the DMP library {path}: {text} (is the disk full, or was the file moved or deleted "
                "while in use?); nothing was changed by this request"
            ) from None
        raise _corrupt(path, text) from None
    except sqlite3.DatabaseError as e:
        text = str(e)
        raise _corrupt(path, "it is not an SQLite database" if "not a database" in text else text) from None


def _writable(p: Path) -> bool:
    """Whether this process may write ``p`` and create files beside it (SQLite's -wal and -shm)."""
    return os.access(p, os.W_OK) and os.access(p.parent, os.W_OK)


def _connect_readonly(p: Path, any_thread: bool = False) -> sqlite3.Connection:
    """A connection that reads ``p`` and never writes it; an empty file reads as an empty library.

    SQLite reads a WAL-mode file only where it may create the -shm file beside it. Where this process
    may not (a read-only folder or file system), the file is opened ``immutable``: read as it is, without
    locks, which is sound because no process of this user can be writing it.
    """
    query = "mode=ro" if _writable(p) else "mode=ro&immutable=1"
    uri = "file:" + urllib.parse.quote(str(p)) + "?" + query
    try:
        conn = sqlite3.connect(
            uri, uri=True, isolation_level=None, timeout=BUSY_TIMEOUT_S, check_same_thread=not any_thread
        )
    except sqlite3.Error as e:
        raise DMPLibraryError(f"cannot open the DMP library {p}: {e}") from None
    try:
        with _guard(p):
            _inspect(conn, p)
            version = int(conn.execute("PRAGMA user_version").fetchone()[0])
            if version == SCHEMA_VERSION:
                _check_tables(conn, p)
                return conn
    except BaseException:
        conn.close()
        raise
    conn.close()
    if version > 0:
        raise DMPLibraryError(
            f"the DMP library {p} has the older schema version {version}: open it once for writing (for example "
            "`llmhrc dmp import`) to bring it forward"
        )
    empty = sqlite3.connect(":memory:", isolation_level=None)  # an empty file: nothing stored yet
    _migrate(empty)
    return empty


def _inspect(conn: sqlite3.Connection, path: Path) -> None:
    """Refuse a file from a newer llmhrc or one whose tables are not a library's; reads only."""
    version = int(conn.execute("PRAGMA user_version").fetchone()[0])
    if version > SCHEMA_VERSION:
        raise DMPLibraryError(
            f"the DMP library {path} has schema version {version}, but this llmhrc knows versions up to "
            f"{SCHEMA_VERSION}: upgrade llmhrc to use it (the file was not changed)"
        )
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    if version == 0:
        if tables:
            raise _corrupt(path, f"it is an SQLite database with other tables ({', '.join(sorted(tables))})")
        return
    if version == SCHEMA_VERSION:
        _check_tables(conn, path)


def _check_tables(conn: sqlite3.Connection, path: Path) -> None:
    for table, columns in TABLES.items():
        have = {r[1] for r in conn.execute(f"PRAGMA table_info({table})")}
        missing = [c for c in columns if c not in have]
        if missing:
            what = f"table {table!r} is missing" if not have else f"table {table!r} lacks {', '.join(missing)}"
            raise _corrupt(path, what)


def _migrate(conn: sqlite3.Connection) -> bool:
    """Run the migrations the file still needs, in one transaction; whether any ran."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        version = int(conn.execute("PRAGMA user_version").fetchone()[0])  # again: another process may have migrated
        for target in range(version, SCHEMA_VERSION):
            for statement in MIGRATIONS[target]:
                conn.execute(statement)
        if version < SCHEMA_VERSION:
            conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
    except BaseException:
        with suppress(sqlite3.Error):
            conn.execute("ROLLBACK")
        raise
    conn.execute("COMMIT")
    return version < SCHEMA_VERSION
