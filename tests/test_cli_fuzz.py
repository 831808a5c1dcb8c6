"""Every ``llmhrc`` verb given malformed files, huge numbers, deep JSON and bad paths: a clear error, exit code 2.

The CLI runs through its real entry point (``llmhrc.cli.main``, which the installed ``llmhrc`` script
calls), in this process for speed; each case must end with exit code 2, an ``error``-style message on
stderr and no traceback, before any long work starts. A handful also run as a child process.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from llmhrc import cli

HUGE = str(10**30)


def _bad_files(root: Path) -> dict[str, Path]:
    """Files no verb can use, each broken in its own way."""
    root.mkdir(parents=True, exist_ok=True)
    files = {
        "malformed": b'{"command": "warm up the apple", ',
        "deep": b"[" * 100_000,
        "huge_number": b'{"command": "open the oven", "seed": ' + b"9" * 5000 + b"}\n",
        "nan": b'{"command": "open the oven", "seed": NaN}\n',
        "binary": bytes(range(256)) * 8,
        "empty": b"",
    }
    out = {}
    for name, content in files.items():
        p = root / f"{name}.json"
        p.write_bytes(content)
        out[name] = p
    out["folder"] = root
    out["missing"] = root / "no" / "such" / "file.json"
    return out


# for --library, an empty or a missing file is a new, empty library: the other kinds are broken
LIBRARY_KINDS = ("malformed", "deep", "huge_number", "nan", "binary", "folder")
FILE_OPTIONS: list[list[str]] = [
    ["plan-eval", "--commands", "{f}"],
    ["plan", "open the oven", "--skills", "{f}"],
    ["plan", "open the oven", "--examples", "{f}"],
    ["plan", "open the oven", "--library", "{f}"],
    ["plan", "open the oven", "--gguf", "{f}"],
    ["planner", "baseline", "--train", "{f}"],
    ["planner", "baseline", "--heldout", "{f}"],
    ["run", "open the oven", "--library", "{f}"],
    ["teach", "open_oven", "--library", "{f}"],
    ["sim", "run-sequence", "--task", "open_oven", "--seeds", "1", "--library", "{f}"],
    ["dmp", "list", "--library", "{f}"],
    ["dmp", "show", "open_oven", "--library", "{f}"],
    ["dmp", "import", "{f}"],
    ["perceive", "--weights", "{f}"],
    ["perception", "eval", "--weights", "{f}", "--data", "{f}"],
    ["eval", "--tasks", "open_oven", "--trials", "1", "--weights", "{f}"],
    ["eval", "--tasks", "open_oven", "--trials", "1", "--examples", "{f}"],
    ["serve", "--token-file", "{f}"],
]

ARGUMENTS: list[list[str]] = [
    # huge and out-of-range numbers
    ["plan", "open the oven", "--seed", HUGE],
    ["plan", "open the oven", "--seed", "-1"],
    ["plan", "open the oven", "--shots", HUGE],
    ["plan", "open the oven", "--max-tokens", HUGE],
    ["plan", "open the oven", "--threads", HUGE],
    ["perceive", "--seed", HUGE],
    ["sim", "render", "--seed", HUGE],
    ["sim", "run-sequence", "--task", "open_oven", "--seeds", HUGE],
    ["sim", "run-sequence", "--task", "open_oven", "--start", HUGE],
    ["run", "open the oven", "--seed", HUGE],
    ["run", "open the oven", "--realtime", "nan"],
    ["run", "open the oven", "--realtime", "-1"],
    ["teach", "open_oven", "--seed", HUGE],
    ["serve", "--seed", HUGE],
    ["serve", "--realtime", "inf"],
    ["serve", "--port", "70000"],
    ["eval", "--trials", HUGE],
    ["eval", "--workers", HUGE],
    ["eval", "--timeout", "nan"],
    ["planner", "corpus", "--train", HUGE],
    ["perception", "dataset", "--train", HUGE],
    ["demo", "--seed", HUGE],
    # bad paths
    ["sim", "render", "--out", "/proc/no/such/scene.png"],
    ["plan-eval", "--out", "/dev/null/x.json", "--limit", "1"],
    ["perceive", "--out", "/dev/null/dir"],
    ["dmp", "export", "/dev/null/x", "--library", "{lib}"],
    ["dmp", "plot", "open_oven", "--out", "/dev/null/x.png", "--library", "{lib}"],
    ["run", "open the oven", "--runs-dir", "/dev/null/runs"],
    ["demo", "--out", "/dev/null/demo"],
    # bad text
    ["plan", "\x01\x02\x03"],
    ["plan", ""],
    ["plan", "x" * 5000],
    ["plan", "warm up the apple \udcff"],
    ["run", "   "],
    ["plan", "open the oven", "--goal", "on(((apple"],
    ["plan", "open the oven", "--task", "nope"],
    ["plan", "open the oven", "--mode", "nope"],
    ["plan", "open the oven", "--similarity", "nope"],
    ["run", "open the oven", "--detector", "nope"],
    ["run", "open the oven", "--demonstrator", "nope"],
    ["perceive", "--detector", "nope"],
    ["eval", "--tasks", "nope,also_nope"],
    ["eval", "--detector", "nope"],
    ["teach", "nope"],
    ["teach", "open_oven", "--demonstrator", "nope"],
    ["serve", "--token", "short"],
    ["serve", "--token", " " * 20],
    ["serve", "--detector", "nope"],
    ["demo", "--detector", "nope"],
    ["dmp", "rename", "open_oven", "Bad Name", "--library", "{lib}"],
    ["dmp", "rename", "open_oven", "x" * 300, "--library", "{lib}"],
    ["dmp", "show", "[/]", "--library", "{lib}"],
    ["dmp", "delete", "nope", "--yes", "--library", "{lib}"],
    ["dmp", "plot", "open_oven", "--renderer", "nope", "--library", "{lib}"],
]


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    return _bad_files(tmp_path / "bad")  # fresh for each case: a verb that writes must not change the next case


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> Path:
    from llmhrc.dmp import CartesianDMP
    from llmhrc.skills.dmp_library import DMPLibrary
    from test_dmp_library import _demo, _skill

    path = tmp_path_factory.mktemp("lib") / "lib.sqlite"
    demo = _demo()
    with DMPLibrary.open(path) as lib:
        lib.save(_skill(CartesianDMP(n_basis=15).fit_trajectory(demo), demo, name="open_oven"))
    return path


def _main(args: list[str], capsys, monkeypatch, tmp_path: Path) -> tuple[int, str]:
    monkeypatch.setenv("LLMHRC_HOME", str(tmp_path / "home"))
    monkeypatch.delenv("LLMHRC_DEBUG", raising=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["llmhrc", *args])
    with pytest.raises(SystemExit) as ended:
        cli.main()
    out = capsys.readouterr()
    code = ended.value.code
    return (code if isinstance(code, int) else 1), out.out + out.err


def _check(code: int, output: str, args: list[str]) -> None:
    assert "Traceback" not in output, output
    assert code == 2, (args, code, output[-600:])
    lowered = output.lower()
    assert "error" in lowered or "invalid" in lowered or "usage" in lowered, output[-600:]


KINDS = ("malformed", "deep", "huge_number", "nan", "binary", "empty", "folder", "missing")
FILE_CASES = [
    pytest.param(t, k, id=f"{' '.join(a for a in t if a != '{f}')} [{k}]")
    for t in FILE_OPTIONS
    for k in KINDS
    if "--library" not in t or k in LIBRARY_KINDS
]


@pytest.mark.parametrize(("template", "kind"), FILE_CASES)
def test_a_verb_given_a_broken_file_fails_cleanly(template, kind, files, capsys, monkeypatch, tmp_path):
    args = [a.replace("{f}", str(files[kind])) for a in template]
    _check(*_main(args, capsys, monkeypatch, tmp_path), args)


@pytest.mark.parametrize("template", ARGUMENTS, ids=lambda t: " ".join(t)[:60])
def test_a_verb_given_a_bad_argument_fails_cleanly(template, library, capsys, monkeypatch, tmp_path):
    args = [a.replace("{lib}", str(library)) for a in template]
    _check(*_main(args, capsys, monkeypatch, tmp_path), args)


@pytest.mark.parametrize(
    "args",
    [
        ["dmp", "import", "{deep}"],
        ["plan-eval", "--commands", "{huge_number}"],
        ["plan", "\x01"],
        ["sim", "render", "--seed", HUGE],
    ],
)
def test_the_installed_entry_point_fails_cleanly_too(args, files, tmp_path):
    argv = [a.replace("{deep}", str(files["deep"])).replace("{huge_number}", str(files["huge_number"])) for a in args]
    res = subprocess.run(
        [sys.executable, "-m", "llmhrc.cli", *argv],
        capture_output=True,
        text=True,
        env={**os.environ, "LLMHRC_HOME": str(tmp_path), "PYTHONWARNINGS": "ignore"},
        cwd=tmp_path,
        timeout=300,
    )
    _check(res.returncode, res.stdout + res.stderr, argv)
