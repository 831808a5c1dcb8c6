"""The DMP library under concurrent use by several processes: nothing committed is ever lost.

A holder process keeps the library open the way ``llmhrc serve`` does (one long-lived connection, and a
fresh one opened per request) and saves skills, while other processes run ``llmhrc dmp list``, ``show``
and ``export`` and save skills of their own, for a bounded time. Afterwards every skill any process
reported as committed is in the file, and ``PRAGMA integrity_check`` is ok.

On the code before issue 15 this lost skills: opening the library a second time read its header with a
plain ``open()``, whose ``close()`` dropped the holder's POSIX locks, so a reader that closed believed it
was the last user, checkpointed and deleted the write-ahead log under the holder.
"""

from __future__ import annotations

import os
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from conftest import exported_skill, free_port
from llmhrc.skills.dmp_library import DMPLibrary

SECONDS = 6.0  # how long the processes work side by side

# saves PREFIX_0, PREFIX_1, … until the deadline (or until the file STOP exists), printing each name once its
# transaction has committed; between saves it opens the library again and reads it, as the supervisor does
SAVER = textwrap.dedent(
    """
    import os, sys, time
    from dataclasses import replace
    from llmhrc.skills.dmp_library import DMPLibrary, read_skill_file

    path, source, prefix, seconds = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
    pause, stop = (float(sys.argv[5]), sys.argv[6]) if len(sys.argv) > 6 else (0.01, "")
    base = read_skill_file(source)
    held = DMPLibrary.open(path)
    deadline = time.monotonic() + seconds
    i = 0
    while time.monotonic() < deadline and not (stop and os.path.exists(stop)):
        with DMPLibrary.open(path) as per_request:
            per_request.names()
        name = f"{prefix}_{i}"
        held.save(replace(base, name=name, subtask=f"{prefix} sub-task {i}", sequence=(f"dmp_publish({name})",)))
        print(name, flush=True)
        i += 1
        time.sleep(pause)
    held.close()
    """
)


def _cli() -> list[str]:
    return [sys.executable, "-m", "llmhrc.cli"]


def _readers(library: Path, out: Path, seconds: float, stop: Path | None = None) -> str:
    """A shell loop of read-only CLI verbs against ``library`` until the deadline (or until ``stop`` exists)."""
    cli = " ".join(_cli())
    return textwrap.dedent(
        f"""
        end=$(( $(date +%s) + {int(seconds)} ))
        n=0
        while [ $(date +%s) -lt $end ] && [ ! -e "{stop or "/nonexistent"}" ]; do
          {cli} dmp list --library {library} --json > /dev/null || echo "list failed" >&2
          {cli} dmp show base --library {library} --json > /dev/null || echo "show failed" >&2
          {cli} dmp export {out}/$n --library {library} > /dev/null || echo "export failed" >&2
          n=$((n + 1))
        done
        """
    )


@pytest.fixture
def exported(tmp_path: Path) -> Path:
    return exported_skill(tmp_path, "base")


def _env(tmp_path: Path) -> dict[str, str]:
    return {**os.environ, "LLMHRC_HOME": str(tmp_path / "home"), "PYTHONWARNINGS": "ignore"}


def test_skills_saved_while_other_processes_list_show_export_and_save_are_all_kept(tmp_path, exported):
    path = tmp_path / "lib.sqlite"
    with DMPLibrary.open(path) as lib:
        lib.import_([exported])
    env = _env(tmp_path)
    savers = [
        subprocess.Popen(
            [sys.executable, "-c", SAVER, str(path), str(exported), prefix, str(SECONDS)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for prefix in ("holder", "other")
    ]
    readers = [
        subprocess.Popen(
            ["bash", "-c", _readers(path, tmp_path / f"exports{k}", SECONDS)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        for k in range(2)
    ]
    committed: list[str] = []
    for p in savers:
        out, err = p.communicate(timeout=SECONDS + 120)
        assert p.returncode == 0, err
        committed += out.split()
    for p in readers:
        _, err = p.communicate(timeout=SECONDS + 120)
        assert p.returncode == 0 and "failed" not in err, err
    assert sum(name.startswith("holder_") for name in committed) >= 10
    assert sum(name.startswith("other_") for name in committed) >= 10
    with DMPLibrary.open(path, readonly=True) as lib:
        names = set(lib.names())
        assert set(committed) <= names, sorted(set(committed) - names)
        assert len(lib.skills()) == len(committed) + 1  # every row decodes
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()


def test_a_read_only_verb_in_another_process_never_empties_a_holders_library(tmp_path, exported):
    """The issue's 5-second sequence: A holds the library and saves, B lists, A saves again and closes.

    On this machine the sequence alone kept both skills on the old code too; the loss needs the timing of
    the stress test above, which fails there. This one guards the exact steps the report gave.
    """
    path = tmp_path / "lib.sqlite"
    env = _env(tmp_path)
    from llmhrc.skills.dmp_library import read_skill_file

    base = read_skill_file(exported)
    from dataclasses import replace

    a = DMPLibrary.open(path)
    with DMPLibrary.open(path) as again:  # the supervisor opens the file again per request
        again.names()
    a.save(replace(base, name="first"))
    listed = subprocess.run([*_cli(), "dmp", "list", "--library", str(path), "--json"], env=env, capture_output=True)
    assert listed.returncode == 0, listed.stderr
    a.save(replace(base, name="second"))
    a.close()
    time.sleep(0.1)
    with DMPLibrary.open(path, readonly=True) as lib:
        assert lib.names() == ["first", "second"]
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()


# --- the same, with `llmhrc serve` holding the library and the CLI working beside it --------------------


def _wait_state(base: str, headers: dict[str, str], states: tuple[str, ...], timeout_s: float = 180.0) -> dict:
    import requests

    deadline = time.monotonic() + timeout_s
    while True:
        st = requests.get(f"{base}/api/status", headers=headers, timeout=10).json()
        if st["state"] in states:
            return st
        assert time.monotonic() < deadline, f"still {st['state']} after {timeout_s:.0f} s: {st.get('reason')}"
        time.sleep(0.2)


def test_skills_taught_through_serve_survive_the_cli_reading_and_writing_beside_it(tmp_path, exported):
    import requests

    path = tmp_path / "lib.sqlite"
    with DMPLibrary.open(path) as lib:
        lib.import_([exported])
    token = "concurrency-test-token-0123"
    (tmp_path / "token").write_text(token + "\n")
    port = free_port()
    env = _env(tmp_path)
    server = subprocess.Popen(
        [*_cli(), "serve", "--task", "open_oven", "--seed", "0", "--detector", "truth", "--realtime", "0",
         "--library", str(path), "--port", str(port), "--token-file", str(tmp_path / "token")],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip
    base, auth = f"http://127.0.0.1:{port}", {"Authorization": f"Bearer {token}"}
    cli_side: list[subprocess.Popen[str]] = []
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                if requests.get(f"{base}/api/status", headers=auth, timeout=2).status_code == 200:
                    break
            except requests.ConnectionError:
                pass
            assert server.poll() is None and time.monotonic() < deadline, "serve did not come up"
            time.sleep(0.2)
        # beside it, for the whole test: readers, and a saver committing skills of its own
        stop = tmp_path / "stop"
        cli_side = [
            subprocess.Popen(["bash", "-c", _readers(path, tmp_path / "exports", 400, stop)],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=env),
            subprocess.Popen([sys.executable, "-c", SAVER, str(path), str(exported), "cli", "400", "0.2", str(stop)],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env),
        ]  # fmt: skip
        taught: list[str] = []
        requests.post(f"{base}/api/command", json={"command": "open the oven"}, headers=auth, timeout=10)
        _wait_state(base, auth, ("review",))
        assert requests.post(f"{base}/api/approve", headers=auth, timeout=10).status_code == 200
        _wait_state(base, auth, ("needs_help",))
        for names in (None, {"open_oven_handle": "pull_oven_handle", "open_oven_handle_ex": "swing_oven_door"}):
            res = requests.post(f"{base}/api/teach/start", json={"subtask": 0, "demonstrator": "scripted"},
                                headers=auth, timeout=10)  # fmt: skip
            assert res.status_code == 200, res.text
            proposal = _wait_state(base, auth, ("teach_review",))["teach"]
            res = requests.post(f"{base}/api/teach/save", json={"names": names}, headers=auth, timeout=10)
            assert res.status_code == 200, res.text
            taught += list(names.values()) if names else proposal["skills"]
            _wait_state(base, auth, ("done",))
            listed = requests.get(f"{base}/api/skills", headers=auth, timeout=10).json()
            assert set(taught) <= {s["name"] for s in listed}
    finally:
        (tmp_path / "stop").touch()
        for p in cli_side:
            p.wait(timeout=120)
        server.terminate()
        server.communicate(timeout=60)
    committed = cli_side[1].stdout.read().split() if cli_side[1].stdout else []
    assert cli_side[0].returncode == 0 and "failed" not in (cli_side[0].stderr.read() or "")
    assert len(committed) >= 10 and len(taught) == 4
    with DMPLibrary.open(path, readonly=True) as lib:
        names = set(lib.names())
        assert set(taught) | set(committed) <= names, sorted((set(taught) | set(committed)) - names)
        assert lib.load("pull_oven_handle").sequence[0] == "dmp_publish(pull_oven_handle)"
    con = sqlite3.connect(path)
    assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    con.close()
