"""Bounds on what the DMP library stores and reads, and the messages its verbs give (issue 15, items 4, 5, 8, 9).

Each test reproduces a reported defect on a real SQLite file through the real CLI: an imported DMP of a
day at a millisecond, a 300-character name, a crafted file whose skill names escape their folder, deep
or huge-number JSON, a damaged file, a read-only library, a missing one.
"""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from conftest import exported_skill
from llmhrc.cli import app
from llmhrc.dmp import CartesianDMP
from llmhrc.skills.dmp_library import MAX_NAME_LENGTH, DMPLibrary, DMPLibraryError
from test_dmp_library import _demo, _skill

runner = CliRunner()


@pytest.fixture
def exported(tmp_path: Path) -> Path:
    return exported_skill(tmp_path, "open_oven")


def _edited(exported: Path, dest: Path, change) -> Path:
    data = json.loads(exported.read_text())
    change(data)
    dest.write_text(json.dumps(data))
    return dest


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    """The installed entry point in a child process: what a person at a terminal gets, traceback or not."""
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    return subprocess.run([sys.executable, "-m", "llmhrc.cli", *args], capture_output=True, text=True, env=env)


def _clean_failure(res: subprocess.CompletedProcess[str], *words: str) -> None:
    out = res.stdout + res.stderr
    assert res.returncode == 2, out
    assert "Traceback" not in out and "error:" in out, out
    flat = " ".join(out.split())
    for w in words:
        assert w in flat, (w, flat)


# --- item 4: unbounded imported skills ----------------------------------------------------------


def test_importing_a_dmp_of_a_day_at_a_millisecond_is_refused_before_anything_allocates(tmp_path, exported):
    huge = _edited(exported, tmp_path / "huge.json", lambda d: d["dmp"].update(duration=1e5, dt=1e-3))
    lib = tmp_path / "lib.sqlite"
    res = _cli("dmp", "import", str(huge), "--library", str(lib))
    _clean_failure(res, "duration must be at most 600 s")
    fine_but_slow = _edited(exported, tmp_path / "slow.json", lambda d: d["dmp"].update(duration=500.0, dt=1e-4))
    _clean_failure(_cli("dmp", "import", str(fine_but_slow), "--library", str(lib)), "at most 100000")
    with DMPLibrary.open(lib, readonly=True) as opened:
        assert opened.names() == []


def test_a_name_over_the_limit_is_refused_on_import_and_export_keeps_working(tmp_path, exported):
    lib = tmp_path / "lib.sqlite"
    long_name = _edited(exported, tmp_path / "long.json", lambda d: d.update(name="a" * 300))
    _clean_failure(_cli("dmp", "import", str(long_name), "--library", str(lib)), f"at most {MAX_NAME_LENGTH}")
    assert _cli("dmp", "import", str(exported), "--library", str(lib)).returncode == 0
    res = _cli("dmp", "export", str(tmp_path / "out"), "--library", str(lib))
    assert res.returncode == 0 and [p.name for p in (tmp_path / "out").iterdir()] == ["open_oven.json"]


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("description", "d" * 501, "at most 500"),
        ("description", "bell\x07", "control character U+0007"),
        ("subtask", "s" * 201, "at most 200"),
        ("target", "../oven", "invalid target"),
        ("sequence", ["__import__('os').system('x')"], "not a plain call"),
        ("sequence", ["dmp_publish(a.b)"], "must be names, strings or numbers"),
        ("sequence", ["dmp_publish(x)"] * 65, "at most 64"),
        ("name", "open_oven\n", "invalid skill name"),
    ],
)
def test_every_stored_field_is_bounded_on_import(tmp_path, exported, field, value, message):
    bad = _edited(exported, tmp_path / "bad.json", lambda d: d.update({field: value}))
    _clean_failure(_cli("dmp", "import", str(bad), "--library", str(tmp_path / "lib.sqlite")), message)


# --- item 5: names read from a library file are checked -------------------------------------------


def _crafted(tmp_path: Path, exported: Path, name: str) -> Path:
    lib = tmp_path / "crafted.sqlite"
    with DMPLibrary.open(lib) as opened:
        opened.import_([exported])
    con = sqlite3.connect(lib)
    con.execute("UPDATE skills SET name = ?", (name,))
    con.commit()
    con.close()
    return lib


@pytest.mark.parametrize("name", ["../../../../tmp/llmhrc-escaped", "/tmp/llmhrc-escaped", "x" * 300])
def test_a_crafted_files_skill_names_never_reach_the_file_system(tmp_path, exported, name):
    lib = _crafted(tmp_path, exported, name)
    out = tmp_path / "deep" / "export"
    before = set(Path("/tmp").glob("llmhrc-escaped*"))
    _clean_failure(_cli("dmp", "export", str(out), "--library", str(lib)), "invalid name")
    _clean_failure(_cli("dmp", "plot", name, "--library", str(lib)), "invalid name")
    assert set(Path("/tmp").glob("llmhrc-escaped*")) == before
    assert not out.exists() or list(out.iterdir()) == []
    res = _cli("dmp", "list", "--library", str(lib))
    _clean_failure(res, "invalid name", "llmhrc dmp rename")
    # the advice works: the crafted skill can be renamed to a good name and then used
    assert _cli("dmp", "rename", name, "recovered", "--library", str(lib)).returncode == 0
    assert _cli("dmp", "export", str(out), "--library", str(lib)).returncode == 0
    assert [p.name for p in out.iterdir()] == ["recovered.json"]


def test_markup_in_a_crafted_name_is_printed_as_text(tmp_path, exported):
    lib = _crafted(tmp_path, exported, "[/][bold]x")
    res = _cli("dmp", "show", "[/][bold]x", "--library", str(lib))
    _clean_failure(res, "[/][bold]x")


# --- item 8: tracebacks instead of errors ---------------------------------------------------------


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("[" * 100_000, "nests too deeply"),
        ('{"format": "llmhrc-dmp-skill", "version": ' + "9" * 5000 + "}", "too long"),
        ('{"format": "llmhrc-dmp-skill", "version": 1, "name": "a", "x": NaN}', "NaN is not a number"),
        ("\xff\xfe not text", "not UTF-8"),
        ("", "not valid JSON"),
    ],
)
def test_import_of_hostile_json_is_a_clear_error_not_a_traceback(tmp_path, content, message):
    bad = tmp_path / "bad.json"
    bad.write_bytes(content.encode("latin-1") if content.startswith("\xff") else content.encode())
    _clean_failure(_cli("dmp", "import", str(bad), "--library", str(tmp_path / "lib.sqlite")), message)
    assert not (tmp_path / "lib.sqlite").exists() or DMPLibrary.open(tmp_path / "lib.sqlite").names() == []


@pytest.mark.parametrize("verb", [["delete", "open_oven", "--yes"], ["list"], ["show", "open_oven"]])
def test_verbs_on_a_damaged_library_are_clear_errors(tmp_path, exported, verb):
    lib = tmp_path / "lib.sqlite"
    with DMPLibrary.open(lib) as opened:
        opened.import_([exported])
    data = bytearray(lib.read_bytes())
    data[100:4096] = b"\x13" * (4096 - 100)  # the schema page overwritten
    lib.write_bytes(bytes(data))
    _clean_failure(_cli("dmp", *verb, "--library", str(lib)), "not a usable DMP library")


def test_a_damaged_sequence_row_is_named_by_delete_not_a_traceback(tmp_path, exported):
    lib = tmp_path / "lib.sqlite"
    with DMPLibrary.open(lib) as opened:
        opened.import_([exported])
    con = sqlite3.connect(lib)
    con.execute("UPDATE sequences SET calls = '[[[[not json'")
    con.commit()
    con.close()
    res = _cli("dmp", "delete", "open_oven", "--yes", "--library", str(lib))
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr


def test_delete_without_yes_and_without_a_terminal_says_to_confirm(tmp_path, exported):
    lib = tmp_path / "lib.sqlite"
    with DMPLibrary.open(lib) as opened:
        opened.import_([exported])
    res = subprocess.run(
        [sys.executable, "-m", "llmhrc.cli", "dmp", "delete", "open_oven", "--library", str(lib)],
        capture_output=True,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    _clean_failure(res, "--yes")
    with DMPLibrary.open(lib, readonly=True) as opened:
        assert opened.names() == ["open_oven"]


# --- item 9: wrong or side-effecting messages -------------------------------------------------------


def test_list_of_a_missing_library_creates_nothing(tmp_path):
    where = tmp_path / "no" / "such" / "dir" / "x.sqlite"
    res = runner.invoke(app, ["dmp", "list", "--library", str(where), "--json"])
    assert res.exit_code == 0 and json.loads(res.stdout) == []
    assert not (tmp_path / "no").exists()
    for verb in (["show", "a"], ["export", str(tmp_path / "out")], ["plot", "a"]):
        res = runner.invoke(app, ["dmp", *verb, "--library", str(where)])
        assert res.exit_code == 2 and "no DMP library at" in res.output, res.output
    assert not (tmp_path / "no").exists() and not (tmp_path / "out").exists()


def _on_read_only_mount(folder: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """The CLI with ``folder`` bind-mounted read-only in a mount namespace of its own (even root cannot write it)."""
    cli = " ".join([sys.executable, "-m", "llmhrc.cli", *(f"'{a}'" for a in args)])
    script = f"mount --bind -r '{folder}' '{folder}' && exec {cli}"
    return subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True)


def _can_unshare() -> bool:
    try:
        return subprocess.run(["unshare", "-m", "true"], capture_output=True).returncode == 0
    except OSError:
        return False


@pytest.mark.skipif(not _can_unshare(), reason="needs unshare -m (root)")
def test_a_healthy_read_only_library_is_read_and_writes_say_read_only_not_corrupt(tmp_path, exported):
    folder = tmp_path / "shared"
    folder.mkdir()
    lib = folder / "lib.sqlite"
    with DMPLibrary.open(lib) as opened:
        opened.import_([exported])
    listed = _on_read_only_mount(folder, "dmp", "list", "--library", str(lib), "--json")
    assert listed.returncode == 0, listed.stderr
    assert [s["name"] for s in json.loads(listed.stdout)] == ["open_oven"]
    shown = _on_read_only_mount(folder, "dmp", "show", "open_oven", "--library", str(lib), "--json")
    assert shown.returncode == 0 and json.loads(shown.stdout)["name"] == "open_oven", shown.stderr
    res = _on_read_only_mount(folder, "dmp", "rename", "open_oven", "close_oven", "--library", str(lib))
    _clean_failure(res, "is read-only", "can be listed")
    assert "not a usable" not in res.stderr and "start a new library" not in res.stderr
    with DMPLibrary.open(lib, readonly=True) as opened:
        assert opened.names() == ["open_oven"]


def test_a_non_finite_weight_is_named_as_such_not_as_a_shape(tmp_path, exported):
    bad = _edited(exported, tmp_path / "nan.json", lambda d: d["dmp"]["weights"][0].__setitem__(0, 1e400))
    res = _cli("dmp", "import", str(bad), "--library", str(tmp_path / "lib.sqlite"))
    _clean_failure(res)
    assert "got shape (15, 7)" not in res.stderr


def test_the_library_api_refuses_what_the_cli_refuses(tmp_path):
    from dataclasses import replace

    demo = _demo()
    skill = _skill(CartesianDMP(n_basis=15).fit_trajectory(demo), demo, name="ok")
    with DMPLibrary.open(tmp_path / "lib.sqlite") as lib:
        for bad in ("a" * 65, "../x", "x\n", ""):
            with pytest.raises(DMPLibraryError):
                lib.save(replace(skill, name=bad))
        with pytest.raises(DMPLibraryError, match="both named twice"):
            lib.save_all([replace(skill, name="twice"), replace(skill, name="twice")])
        with pytest.raises(DMPLibraryError):
            lib.save_all([replace(skill, name="first"), replace(skill, name="Bad")])
        assert lib.names() == []  # all or nothing
        lib.save_all([replace(skill, name="first"), replace(skill, name="second")])
        assert lib.names() == ["first", "second"]
