"""The DMP library on real SQLite files: round trips, names, export/import, paths, bad files, a killed save, the CLI."""

from __future__ import annotations

import json
import sqlite3
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from typer.testing import CliRunner

from llmhrc.cli import app
from llmhrc.core import LlmhrcError, Pose
from llmhrc.core.goals import parse_goal
from llmhrc.dmp import CartesianDMP, PoseTrajectory
from llmhrc.dmp.cartesian import quat_multiply, rotvec_to_quat
from llmhrc.skills import dmp_library
from llmhrc.skills.dmp_library import (
    DMPLibrary,
    DMPLibraryError,
    StoredSkill,
    UnknownSkillError,
    read_skill_file,
)
from llmhrc.skills.learned import LearnedSkill

runner = CliRunner()
FRAME = Pose((1.2, -0.3, 0.45), (0.7071067811865476, 0.0, 0.0, 0.7071067811865476))
SEQUENCE = ("move_to_position(oven_handle)", "dmp_publish(open_oven_handle)", "gripper_control(open)")


def _demo(n: int = 150, duration: float = 1.5) -> PoseTrajectory:
    """A reach with a lift, a wrist turn and a closing gripper, in the target's frame, at rest at both ends."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    mj = 10 * s**3 - 15 * s**4 + 6 * s**5
    pos = np.stack([-0.3 + 0.25 * mj, 0.05 * mj, 0.1 * mj + 0.05 * np.sin(np.pi * mj) ** 2], axis=1)
    quat = quat_multiply(rotvec_to_quat((0.8 * mj)[:, None] * np.array([0.0, 0.0, 1.0])), [0.0, 1.0, 0.0, 0.0])
    return PoseTrajectory(t, pos, quat, gripper=0.1 - 0.07 * mj)


@pytest.fixture(scope="module")
def demo() -> PoseTrajectory:
    return _demo()


@pytest.fixture(scope="module")
def dmp(demo: PoseTrajectory) -> CartesianDMP:
    return CartesianDMP(n_basis=15).fit_trajectory(demo)


def _skill(dmp: CartesianDMP, demo: PoseTrajectory, name: str = "open_oven_handle", **kw: object) -> StoredSkill:
    fields: dict[str, object] = {
        "description": "opens the oven door by its handle",
        "target": "oven_handle",
        "effects": parse_goal("door_open(oven)"),
        "subtask": "open the oven",
        "sequence": SEQUENCE,
        "created": "2024-05-01T12:00:00+00:00",
    }
    fields.update(kw)
    return StoredSkill(name=name, dmp=dmp, demo=demo, frame=FRAME, **fields)  # type: ignore[arg-type]


def _same_rollout(a: CartesianDMP, b: CartesianDMP) -> None:
    ra, rb = a.rollout(), b.rollout()
    for attr in ("times", "positions", "quaternions", "gripper", "velocities", "angular_velocities"):
        assert np.array_equal(getattr(ra, attr), getattr(rb, attr)), attr


def _same_skill(a: StoredSkill, b: StoredSkill) -> None:
    for attr in ("name", "description", "target", "effects", "grasps", "subtask", "sequence", "created", "frame"):
        assert getattr(a, attr) == getattr(b, attr), attr
    for attr in ("times", "positions", "quaternions", "gripper"):
        assert np.array_equal(getattr(a.demo, attr), getattr(b.demo, attr)), attr
    assert a.dmp.to_dict() == b.dmp.to_dict()
    _same_rollout(a.dmp, b.dmp)


@pytest.fixture
def lib(tmp_path: Path):
    with DMPLibrary.open(tmp_path / "lib" / "skills.sqlite") as library:
        yield library


# --- storing and reading ----------------------------------------------------------------------


def test_a_saved_skill_loads_back_identically_and_its_rollout_is_the_same(lib, dmp, demo):
    saved = lib.save(_skill(dmp, demo))
    assert lib.path.is_file() and lib.path.parent.name == "lib"  # parent folders were created
    loaded = lib.load("open_oven_handle")
    _same_skill(saved, loaded)
    assert loaded.frame == FRAME and loaded.samples == len(demo.times) and loaded.sequence == SEQUENCE
    assert lib.learned() == [
        LearnedSkill(
            "open_oven_handle", "opens the oven door by its handle", "oven_handle", parse_goal("door_open(oven)")
        )
    ]
    assert loaded.to_learned() == lib.learned()[0]
    assert lib.sequence_for("Open  the OVEN") == SEQUENCE and lib.sequence_for("close the oven") is None
    mode = sqlite3.connect(lib.path).execute("PRAGMA journal_mode").fetchone()[0]
    assert mode == "wal"


def test_the_row_holds_the_documented_columns(lib, dmp, demo):
    lib.save(_skill(dmp, demo))
    con = sqlite3.connect(lib.path)
    assert con.execute("PRAGMA user_version").fetchone()[0] == dmp_library.SCHEMA_VERSION == 1
    row = con.execute("SELECT effects, grasps, frame, dmp, demo FROM skills").fetchone()
    assert json.loads(row[0]) == ["door_open(oven)"] and row[1] == 0
    assert json.loads(row[2]) == [*FRAME.position, *FRAME.quaternion]
    assert json.loads(row[3])["type"] == "cartesian_dmp"
    assert row[4][:6] == b"\x93NUMPY"  # .npy bytes of the (n, 9) demonstration
    assert json.loads(con.execute("SELECT calls FROM sequences").fetchone()[0]) == list(SEQUENCE)


def test_save_refuses_an_existing_name_unless_replace(lib, dmp, demo):
    lib.save(_skill(dmp, demo))
    with pytest.raises(DMPLibraryError, match=r"already in the DMP library.*replace"):
        lib.save(_skill(dmp, demo, description="other"))
    assert lib.load("open_oven_handle").description == "opens the oven door by its handle"
    lib.save(_skill(dmp, demo, description="other"), replace=True)
    assert lib.load("open_oven_handle").description == "other" and lib.names() == ["open_oven_handle"]


def test_save_refuses_a_bad_skill_and_stores_nothing(lib, dmp, demo):
    with pytest.raises(DMPLibraryError, match="not a call"):
        lib.save(_skill(dmp, demo, sequence=("move_to_position oven",)))
    with pytest.raises(DMPLibraryError, match="fitted CartesianDMP"):
        lib.save(_skill(CartesianDMP(), demo))
    with pytest.raises(DMPLibraryError, match="invalid skill name"):
        lib.save(_skill(dmp, demo, name="Open-Oven"))
    bad = PoseTrajectory(demo.times, demo.positions[:-1], demo.quaternions)
    with pytest.raises(DMPLibraryError, match="positions"):
        lib.save(_skill(dmp, bad))
    assert lib.names() == [] and lib.sequences() == {}


def test_loading_an_unknown_skill_is_a_key_error_that_lists_the_known_names(lib, dmp, demo):
    lib.save(_skill(dmp, demo))
    lib.save(_skill(dmp, demo, name="close_oven"))
    with pytest.raises(UnknownSkillError) as info:
        lib.load("open_microwave")
    assert isinstance(info.value, KeyError) and isinstance(info.value, LlmhrcError)
    assert "close_oven, open_oven_handle" in str(info.value) and "open_microwave" in str(info.value)


def test_names_delete_and_the_sequences_that_called_the_deleted_skill(lib, dmp, demo):
    lib.save(_skill(dmp, demo))
    lib.save(_skill(dmp, demo, name="close_oven", subtask="close the oven", sequence=("dmp_publish(close_oven)",)))
    assert lib.names() == ["close_oven", "open_oven_handle"] and len(lib) == 2 and "close_oven" in lib
    assert lib.delete("open_oven_handle") == ["open the oven"]
    assert lib.names() == ["close_oven"] and lib.sequence_for("open the oven") is None
    assert lib.sequence_for("close the oven") == ("dmp_publish(close_oven)",)
    with pytest.raises(UnknownSkillError, match="close_oven"):
        lib.delete("open_oven_handle")


def test_rename_updates_the_sequences_and_refuses_collisions_and_invalid_names(lib, dmp, demo):
    lib.save(_skill(dmp, demo))
    lib.save(_skill(dmp, demo, name="close_oven", subtask="close the oven", sequence=("dmp_publish(close_oven)",)))
    lib.rename("open_oven_handle", "open_oven")
    assert lib.names() == ["close_oven", "open_oven"]
    assert lib.sequence_for("open the oven") == (SEQUENCE[0], "dmp_publish(open_oven)", SEQUENCE[2])
    _same_rollout(lib.load("open_oven").dmp, dmp)
    with pytest.raises(DMPLibraryError, match="already in the DMP library"):
        lib.rename("open_oven", "close_oven")
    for bad in ("Open_Oven", "1oven", "open-oven", "", "open oven"):
        with pytest.raises(DMPLibraryError, match="invalid skill name"):
            lib.rename("open_oven", bad)
    with pytest.raises(UnknownSkillError):
        lib.rename("open_microwave", "open_microwave_door")
    assert lib.names() == ["close_oven", "open_oven"]


def test_a_newer_sequence_for_a_subtask_wins_and_an_older_import_does_not_undo_it(lib, dmp, demo, tmp_path):
    lib.save(_skill(dmp, demo, name="old_open_oven", sequence=("dmp_publish(old_open_oven)",)))
    lib.export(tmp_path / "old")
    lib.save(_skill(dmp, demo, created="2024-06-01T00:00:00+00:00"))
    assert lib.sequence_for("open the oven") == SEQUENCE
    lib.import_(tmp_path / "old", replace=True)
    assert lib.sequence_for("open the oven") == SEQUENCE
    assert lib.load("old_open_oven").sequence == SEQUENCE  # on load: the sub-task's current sequence


# --- export and import ------------------------------------------------------------------------


def test_export_then_import_into_a_fresh_library_round_trips_everything(lib, dmp, demo, tmp_path):
    lib.save(_skill(dmp, demo))
    no_grip = PoseTrajectory(demo.times, demo.positions, demo.quaternions)
    lib.save(
        _skill(
            CartesianDMP().fit_trajectory(no_grip), no_grip, name="approach_oven", grasps=True, effects=(), subtask=""
        )
    )
    files = lib.export(tmp_path / "export")
    assert sorted(f.name for f in files) == ["approach_oven.json", "open_oven_handle.json"]
    json.loads(files[0].read_text())  # plain JSON
    with DMPLibrary.open(tmp_path / "fresh.sqlite") as fresh:
        assert sorted(fresh.import_(tmp_path / "export")) == ["approach_oven", "open_oven_handle"]
        for name in lib.names():
            _same_skill(lib.load(name), fresh.load(name))
        assert fresh.load("approach_oven").demo.gripper is None and fresh.load("approach_oven").grasps
        assert fresh.sequence_for("open the oven") == SEQUENCE


def test_a_malformed_import_file_is_named_and_nothing_is_imported(lib, dmp, demo, tmp_path):
    lib.save(_skill(dmp, demo))
    lib.save(_skill(dmp, demo, name="close_oven"))
    folder = tmp_path / "export"
    lib.export(folder)
    data = json.loads((folder / "open_oven_handle.json").read_text())
    data["dmp"]["weights"] = data["dmp"]["weights"][:3]  # wrong shape
    (folder / "open_oven_handle.json").write_text(json.dumps(data))
    (folder / "zz_truncated.json").write_text('{"format": "llmhrc-dmp-skill", "version": 1, "name": "zz"')
    with DMPLibrary.open(tmp_path / "fresh.sqlite") as fresh:
        with pytest.raises(DMPLibraryError, match=r"open_oven_handle\.json: malformed skill"):
            fresh.import_(folder)
        with pytest.raises(DMPLibraryError, match=r"zz_truncated\.json"):
            fresh.import_([folder / "close_oven.json", folder / "zz_truncated.json"])
        (folder / "other.json").write_text(json.dumps({"format": "something else"}))
        with pytest.raises(DMPLibraryError, match=r"other\.json is not an exported llmhrc skill"):
            fresh.import_([folder / "close_oven.json", folder / "other.json"])
        assert fresh.names() == [] and fresh.sequences() == {}


def test_import_refuses_name_clashes_as_a_whole_unless_replace(lib, dmp, demo, tmp_path):
    lib.save(_skill(dmp, demo))
    lib.save(_skill(dmp, demo, name="close_oven"))
    lib.export(tmp_path / "export")
    with DMPLibrary.open(tmp_path / "other.sqlite") as other:
        other.save(_skill(dmp, demo, name="close_oven", description="mine"))
        with pytest.raises(DMPLibraryError, match="already has close_oven; nothing imported"):
            other.import_(tmp_path / "export")
        assert other.names() == ["close_oven"] and other.load("close_oven").description == "mine"
        assert sorted(other.import_(tmp_path / "export", replace=True)) == ["close_oven", "open_oven_handle"]
        assert other.load("close_oven").description == "opens the oven door by its handle"
    with pytest.raises(DMPLibraryError, match="no such file"):
        lib.import_(tmp_path / "missing.json")


# --- where the file is ------------------------------------------------------------------------


def test_the_env_var_then_the_config_file_then_the_data_folder_choose_the_file(tmp_path, monkeypatch, dmp, demo):
    config = tmp_path / "config.toml"
    monkeypatch.setenv("LLMHRC_CONFIG", str(config))
    monkeypatch.setenv("LLMHRC_HOME", str(tmp_path / "home"))
    monkeypatch.delenv("LLMHRC_DMP_LIBRARY", raising=False)
    with DMPLibrary.open() as lib:
        assert lib.path == tmp_path / "home" / "dmp_library.sqlite" and lib.path.is_file()
    config.write_text(f'[dmp]\nlibrary = "{tmp_path / "from_config" / "lib.sqlite"}"\n')
    with DMPLibrary.open() as lib:
        assert lib.path == tmp_path / "from_config" / "lib.sqlite"
        lib.save(_skill(dmp, demo))
    monkeypatch.setenv("LLMHRC_DMP_LIBRARY", str(tmp_path / "from_env.sqlite"))
    with DMPLibrary.open() as lib:
        assert lib.path == tmp_path / "from_env.sqlite" and lib.names() == []
    with DMPLibrary.open(tmp_path / "from_config" / "lib.sqlite") as lib:  # the argument beats both
        assert lib.names() == ["open_oven_handle"]


# --- bad files --------------------------------------------------------------------------------


def test_a_file_that_is_not_sqlite_is_refused_and_left_untouched(tmp_path):
    path = tmp_path / "skills.sqlite"
    content = b"these are my notes, not a database\n" * 40
    path.write_bytes(content)
    with pytest.raises(DMPLibraryError) as info:
        DMPLibrary.open(path)
    message = str(info.value)
    assert str(path) in message and "not an SQLite database" in message and "move it aside" in message
    assert "llmhrc dmp import" in message
    assert path.read_bytes() == content and sorted(p.name for p in tmp_path.iterdir()) == ["skills.sqlite"]


def test_an_sqlite_file_with_other_tables_is_refused_and_left_untouched(tmp_path):
    path = tmp_path / "other.sqlite"
    con = sqlite3.connect(path)
    con.execute("CREATE TABLE notes (text TEXT)")
    con.commit()
    con.close()
    before = path.read_bytes()
    with pytest.raises(DMPLibraryError, match="other tables \\(notes\\)"):
        DMPLibrary.open(path)
    assert path.read_bytes() == before


def test_a_library_missing_a_table_is_refused(tmp_path):
    path = tmp_path / "lib.sqlite"
    DMPLibrary.open(path).close()
    con = sqlite3.connect(path)
    con.execute("DROP TABLE sequences")
    con.commit()
    con.close()
    with pytest.raises(DMPLibraryError, match="table 'sequences' is missing"):
        DMPLibrary.open(path)


def test_a_library_from_a_newer_llmhrc_is_refused_without_changes(tmp_path, dmp, demo):
    path = tmp_path / "lib.sqlite"
    with DMPLibrary.open(path) as lib:
        lib.save(_skill(dmp, demo))
    con = sqlite3.connect(path)
    con.execute("PRAGMA user_version = 7")
    con.commit()
    con.close()
    files = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    with pytest.raises(DMPLibraryError) as info:
        DMPLibrary.open(path)
    assert (
        "schema version 7" in str(info.value) and "up to 1" in str(info.value) and "upgrade llmhrc" in str(info.value)
    )
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == files


def test_an_older_library_is_migrated_forward_and_keeps_its_skills(tmp_path, monkeypatch, dmp, demo):
    path = tmp_path / "lib.sqlite"
    with DMPLibrary.open(path) as lib:
        lib.save(_skill(dmp, demo))
    v2 = ("ALTER TABLE skills ADD COLUMN notes TEXT NOT NULL DEFAULT ''",)
    monkeypatch.setattr(dmp_library, "MIGRATIONS", [*dmp_library.MIGRATIONS, v2])
    monkeypatch.setattr(dmp_library, "SCHEMA_VERSION", 2)
    with DMPLibrary.open(path) as lib:
        _same_rollout(lib.load("open_oven_handle").dmp, dmp)
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA user_version").fetchone()[0] == 2
    assert "notes" in {r[1] for r in con.execute("PRAGMA table_info(skills)")}


def test_a_row_with_malformed_dmp_json_is_reported_by_name_and_the_others_still_load(lib, dmp, demo):
    lib.save(_skill(dmp, demo))
    lib.save(_skill(dmp, demo, name="close_oven"))
    con = sqlite3.connect(lib.path)
    con.execute('UPDATE skills SET dmp = \'{"type": "cartesian_dmp", "n_basis": 15\' WHERE name = \'close_oven\'')
    con.commit()
    con.close()
    with pytest.raises(DMPLibraryError, match=r"skill 'close_oven' .* malformed dmp.*llmhrc dmp delete close_oven"):
        lib.load("close_oven")
    _same_rollout(lib.load("open_oven_handle").dmp, dmp)
    assert lib.names() == ["close_oven", "open_oven_handle"]
    lib.delete("close_oven")
    assert lib.names() == ["open_oven_handle"]


# --- a process killed in the middle of a save -------------------------------------------------

CHILD = textwrap.dedent(
    """
    import os, signal, sys
    from dataclasses import replace
    from llmhrc.skills.dmp_library import DMPLibrary, read_skill_file

    base = read_skill_file(sys.argv[2])
    lib = DMPLibrary.open(sys.argv[1])
    lib._conn.execute("PRAGMA cache_size = 1")  # spill uncommitted pages into the WAL before the commit

    def die_at_commit(sql):
        if sql.strip().upper() == "COMMIT":
            print("killing myself before the commit", flush=True)
            os.kill(os.getpid(), signal.SIGKILL)

    for i in range(5):
        if i == 3:  # the insert statements of this save run, then the process dies inside the transaction
            lib._conn.set_trace_callback(die_at_commit)
        lib.save(replace(base, name=f"skill_{i}", subtask=f"sub-task {i}", sequence=(f"dmp_publish(skill_{i})",)))
        print(f"saved skill_{i}", flush=True)
    """
)


def test_a_process_killed_mid_save_leaves_older_skills_intact_and_no_partial_skill(tmp_path, dmp, demo):
    with DMPLibrary.open(tmp_path / "seed.sqlite") as seed:
        seed.save(_skill(dmp, demo, name="base"))
        (source,) = seed.export(tmp_path / "export")
    path = tmp_path / "lib.sqlite"
    proc = subprocess.run(
        [sys.executable, "-c", CHILD, str(path), str(source)],
        capture_output=True,
        text=True,
        timeout=60,
        env={"LLMHRC_HOME": str(tmp_path / "home"), "PATH": "/usr/bin:/bin"},
    )
    assert proc.returncode == -9, proc.stderr
    assert proc.stdout.splitlines() == [
        "saved skill_0",
        "saved skill_1",
        "saved skill_2",
        "killing myself before the commit",
    ]
    wal = path.with_name(path.name + "-wal")
    assert wal.is_file() and b"sub-task 3" in wal.read_bytes()  # the unfinished save reached the disk, uncommitted
    with DMPLibrary.open(path) as lib:
        assert lib.names() == ["skill_0", "skill_1", "skill_2"]
        assert lib.sequence_for("sub-task 3") is None
        for i in range(3):
            skill = lib.load(f"skill_{i}")
            assert skill.sequence == (f"dmp_publish(skill_{i})",)
            _same_rollout(skill.dmp, dmp)
        assert sqlite3.connect(path).execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        lib.save(replace(read_skill_file(source), name="skill_3"))  # and the library still takes writes
        assert len(lib) == 4


# --- the CLI ----------------------------------------------------------------------------------


@pytest.fixture
def cli_lib(tmp_path: Path, dmp, demo) -> Path:
    path = tmp_path / "cli.sqlite"
    with DMPLibrary.open(path) as lib:
        lib.save(_skill(dmp, demo, name="open_oven"))
        lib.save(_skill(dmp, demo, name="close_oven", subtask="close the oven", sequence=("dmp_publish(close_oven)",)))
    return path


def _dmp(*args: str, library: Path, input: str | None = None):
    return runner.invoke(app, ["dmp", *args, "--library", str(library)], input=input)


def test_cli_list_shows_a_table_and_json(cli_lib):
    res = _dmp("list", library=cli_lib)
    assert res.exit_code == 0, res.output
    assert "open_oven" in res.stdout and "close_oven" in res.stdout and "door_open(oven)" in res.stdout
    assert "150" in res.stdout
    res = _dmp("list", "--json", library=cli_lib)
    rows = json.loads(res.stdout)
    assert [r["name"] for r in rows] == ["close_oven", "open_oven"] and rows[0]["samples"] == 150


def test_cli_show_json_gives_the_details_and_the_updated_sequence(cli_lib):
    res = _dmp("show", "open_oven", "--json", library=cli_lib)
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["target"] == "oven_handle" and info["effects"] == ["door_open(oven)"]
    assert info["sequence"] == list(SEQUENCE) and info["subtask"] == "open the oven"
    assert info["samples"] == 150 and info["gripper"] is True and 0 <= info["rollout_error_mm"] < 5
    res = _dmp("show", "open_oven", library=cli_lib)
    assert res.exit_code == 0 and "dmp_publish(open_oven_handle)" in res.stdout and "updated sequence" in res.stdout
    res = _dmp("show", "open_microwave", library=cli_lib)
    assert res.exit_code == 2 and "error:" in res.output and "close_oven, open_oven" in res.output


@pytest.mark.parametrize(
    ("renderer", "hide_matplotlib", "used"),
    [("matplotlib", False, "matplotlib"), ("pillow", False, "Pillow"), ("auto", True, "Pillow")],
)
def test_cli_plot_writes_a_png_of_demo_against_rollout(cli_lib, tmp_path, monkeypatch, renderer, hide_matplotlib, used):
    if hide_matplotlib:  # not a runtime dependency: without it the plot is drawn with Pillow
        for module in ("matplotlib", "matplotlib.figure", "matplotlib.backends.backend_agg"):
            monkeypatch.setitem(sys.modules, module, None)
    out = tmp_path / "plots" / f"{renderer}.png"
    res = _dmp("plot", "open_oven", "--out", str(out), "--renderer", renderer, library=cli_lib)
    assert res.exit_code == 0, res.output
    assert f"drawn with {used}" in res.output.replace("\n", " ")
    assert str(out) in res.output.replace("\n", "")
    with Image.open(out) as img:
        img.verify()
    with Image.open(out) as img:
        assert img.format == "PNG" and img.size[0] >= 600 and img.size[1] >= 400
        pixels = np.asarray(img.convert("RGB"))
    assert (pixels.std(axis=(0, 1)) > 5).all()  # something was drawn, not a blank canvas


def test_cli_rename_and_delete(cli_lib):
    res = _dmp("rename", "open_oven", "close_oven", library=cli_lib)
    assert res.exit_code == 2 and "error:" in res.output and "already in the DMP library" in res.output
    res = _dmp("rename", "open_oven", "Open-Oven", library=cli_lib)
    assert res.exit_code == 2 and "invalid skill name" in res.output
    res = _dmp("rename", "open_oven", "open_oven_door", library=cli_lib)
    assert res.exit_code == 0, res.output
    res = _dmp("delete", "close_oven", library=cli_lib, input="n\n")
    assert res.exit_code != 0
    res = _dmp("delete", "close_oven", "--yes", library=cli_lib)
    assert res.exit_code == 0 and "close the oven" in res.output
    res = _dmp("delete", "close_oven", "--yes", library=cli_lib)
    assert res.exit_code == 2 and "no skill 'close_oven'" in res.output
    with DMPLibrary.open(cli_lib) as lib:
        assert lib.names() == ["open_oven_door"]


def test_cli_export_and_import(cli_lib, tmp_path):
    res = _dmp("export", str(tmp_path / "out"), library=cli_lib)
    assert res.exit_code == 0 and "exported 2 skill(s)" in res.output
    fresh = tmp_path / "fresh.sqlite"
    res = _dmp(
        "import", str(tmp_path / "out" / "open_oven.json"), str(tmp_path / "out" / "close_oven.json"), library=fresh
    )
    assert res.exit_code == 0 and "imported 2 skill(s)" in res.output
    res = _dmp("import", str(tmp_path / "out"), library=fresh)
    assert res.exit_code == 2 and "--replace" in res.output
    assert _dmp("import", str(tmp_path / "out"), "--replace", library=fresh).exit_code == 0
    (tmp_path / "out" / "broken.json").write_text("{")
    res = _dmp("import", str(tmp_path / "out"), "--replace", library=fresh)
    assert res.exit_code == 2 and "broken.json" in res.output.replace("\n", "")  # rich wraps long paths
    with DMPLibrary.open(cli_lib) as a, DMPLibrary.open(fresh) as b:
        assert a.names() == b.names() == ["close_oven", "open_oven"]
        _same_skill(a.load("open_oven"), b.load("open_oven"))


def test_cli_reports_a_bad_library_file_as_an_error(tmp_path):
    bad = tmp_path / "bad.sqlite"
    bad.write_text("not a database")
    res = _dmp("list", library=bad)
    assert res.exit_code == 2 and "error:" in res.output and "not an SQLite database" in res.output
    assert bad.read_text() == "not a database"
