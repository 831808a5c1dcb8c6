"""Running the task suite: teaching once, one shared LLM server, trials in parallel, crashes and timeouts.

``evaluate(config)``:

1. teaches the sub-tasks the HRC tasks need (``open_oven``, ``open_cabinet``, ``close_oven``) once,
   with the scripted demonstrator on seed ``teach_seed``, into a fresh DMP library in a temporary
   folder (copied into the output folder by the CLI);
2. starts the embedded ``llama-server`` once in this process (or uses the given provider); the
   workers reach it by URL through ``OpenAICompatibleBackend``;
3. runs the trials — seeds ``first_seed …`` of each task, plus Table II's basic-library trials —
   in worker processes (``run_pool``), or as Ray tasks on a cluster (``run_ray``).

A worker that dies (segfault, ``os._exit``) breaks a ``ProcessPoolExecutor``: the pool is started
again and the trials that were in flight are re-run one at a time, so the one that crashes is
known and recorded as ``worker crashed``; the others run as usual. A trial past the per-trial
timeout is recorded as ``timeout``: the pool's processes are killed (the only way to stop a
running task) and the trials that ran beside it are run again.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from llmhrc.core import LlmhrcError
from llmhrc.evaluation.paper import WITHOUT_HRC_TASKS
from llmhrc.evaluation.trials import LLMEndpoint, TrialFailure, TrialRecord, TrialSettings, TrialSpec, run_trial

TrialFn = Callable[[TrialSpec], TrialRecord]
OnRecord = Callable[[TrialRecord], None]

DEFAULT_TRIALS = 23  # the paper's, per task
DEFAULT_TIMEOUT_S = 300.0
RESTART_GRACE_S = 30.0  # how long the other futures of a broken pool may take to report
# the sub-tasks each HRC task needs taught (``runtime.teach.TEACH_TASKS``)
TEACH_FOR: dict[str, tuple[str, ...]] = {
    "open_oven": ("open_oven",),
    "open_cabinet": ("open_cabinet",),
    "roast_apple": ("open_oven", "close_oven"),
}
# threads per worker: the workers already share the cores
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class EvalError(LlmhrcError):
    """The evaluation cannot run as configured."""


@dataclass(frozen=True)
class EvalConfig:
    """One evaluation.

    Attributes:
        tasks: task ids (``robot.sim.tasks.TASKS``); default: the paper's seven.
        trials: trials per task (seeds ``first_seed …``).
        without_hrc_trials: Table II's trials of Open oven / Open cabinet with the basic library
            only (the paper ran 1 each); only for those of ``tasks`` that are in Table II.
        first_seed: the first evaluation seed; teach_seed: the seed skills are taught on.
        workers: parallel worker processes (or Ray tasks at once; None on Ray = the cluster's CPUs).
        trial_timeout_s: wall-clock limit per trial.
        ray: a Ray address (``auto``, ``ray://host:10001``) or ``local`` (start Ray here); None: processes.
        settings: shared trial settings (detector, planner); ``llm`` and ``library`` are filled in.
        commands: a person's own commands (``evaluation.planning.CommandCase``) run instead of the
            tasks, each on ``trials`` seeds from its own.
    """

    tasks: tuple[str, ...] = ()
    trials: int = DEFAULT_TRIALS
    without_hrc_trials: int = 1
    first_seed: int = 1
    teach_seed: int = 0
    workers: int | None = 2
    trial_timeout_s: float = DEFAULT_TIMEOUT_S
    ray: str | None = None
    settings: TrialSettings = field(default_factory=TrialSettings)
    commands: tuple[Any, ...] = ()


@dataclass
class Evaluation:
    """What ``evaluate`` did: the records in spec order, and what to say about the run."""

    records: list[TrialRecord]
    meta: dict[str, Any]
    library: Path | None  # where the taught library was kept (``keep_library``), if it was
    wall_s: float


def task_ids(config: EvalConfig) -> tuple[str, ...]:
    from llmhrc.robot.sim.tasks import PAPER_TASKS, TASKS

    ids = config.tasks or PAPER_TASKS
    unknown = [t for t in ids if t not in TASKS]
    if unknown:
        raise EvalError(f"unknown task(s) {', '.join(unknown)}; tasks: {', '.join(TASKS)}")
    return tuple(ids)


def trial_specs(config: EvalConfig, settings: TrialSettings) -> list[TrialSpec]:
    """Every trial of ``config``: Table I's (HRC tasks with the taught skills), then Table II's without."""
    from llmhrc.robot.sim.tasks import TASKS

    if config.commands:
        return [
            TrialSpec(
                c.task,
                c.seed + k,
                c.learned,
                settings,
                c.command,
                tuple(map(str, c.goal or ())),
                tuple(map(str, c.start)),
                c.label,
            )
            for c in config.commands
            for k in range(config.trials)
        ]
    ids = task_ids(config)
    seeds = range(config.first_seed, config.first_seed + config.trials)
    specs = [TrialSpec(t, s, TASKS[t].needs_hrc, settings) for t in ids for s in seeds]
    extra = range(config.first_seed, config.first_seed + config.without_hrc_trials)
    specs += [TrialSpec(t, s, False, settings) for t in ids if t in WITHOUT_HRC_TASKS for s in extra]
    return specs


def teach_needed(tasks: Sequence[str]) -> tuple[str, ...]:
    """The sub-tasks to teach for ``tasks``, each once, in a fixed order."""
    need = {s for t in tasks for s in TEACH_FOR.get(t, ())}
    return tuple(s for s in ("open_oven", "open_cabinet", "close_oven") if s in need)


def teach_library(path: Path, subtasks: Sequence[str], seed: int = 0, say: Callable[[str], None] | None = None) -> dict:
    """Teach ``subtasks`` with the scripted demonstrator on scene ``seed`` into a new library at ``path``."""
    from llmhrc.runtime.teach import teach
    from llmhrc.skills.dmp_library import DMPLibrary
    from llmhrc.teleop.recorder import DemonstrationError

    say = say or (lambda _m: None)
    out: dict[str, Any] = {}
    with DMPLibrary.open(path) as lib:
        for sub in subtasks:
            try:
                r = teach(sub, seed, lib, force=True)
            except DemonstrationError as e:
                out[sub] = {"taught": False, "reason": str(e)}
                say(f"could not teach {sub}: {e}")
                continue
            out[sub] = {"taught": r.taught, "skills": r.skills, "success": r.success, "reason": r.reason}
            say(
                f"taught {sub} on seed {seed}: {', '.join(r.skills) or 'nothing'}"
                + ("" if r.success else f" ({r.reason})")
            )
    return out


@contextmanager
def shared_llm(
    base_url: str | None = None,
    model: str | None = None,
    api_key: str | None = None,
    *,
    gguf: Path | None = None,
    lora: str | None = None,
    threads: int = 1,
) -> Iterator[tuple[LLMEndpoint, int, str]]:
    """The server every worker talks to, with the planner's default shots for it, and its name.

    A given provider (flags or ``LLMHRC_LLM_*``) is used as it is; otherwise the embedded server
    is started here, once, and stopped on exit.
    """
    from llmhrc.planner.backends import EmbeddedBackend, OpenAICompatibleBackend, make_backend
    from llmhrc.planner.defaults import default_shots

    backend = make_backend(base_url, model, api_key, gguf=gguf, threads=threads, lora=lora)
    with backend:
        if isinstance(backend, EmbeddedBackend):
            backend.start()
            srv = backend.server
            endpoint = LLMEndpoint(srv.base_url, srv.model.stem, timeout_s=srv.config.request_timeout_s)
            yield endpoint, default_shots(backend), f"embedded {backend.model_name} at {srv.base_url}"
        else:
            assert isinstance(backend, OpenAICompatibleBackend)
            c = backend.config
            yield (
                LLMEndpoint(c.base_url, c.model, c.api_key, c.timeout_s),
                default_shots(backend),
                f"{c.model} at {c.base_url}",
            )


def evaluate(
    config: EvalConfig,
    *,
    llm: LLMEndpoint | None = None,
    provider: dict[str, Any] | None = None,
    keep_library: Path | None = None,
    on_record: OnRecord | None = None,
    on_start: Callable[[int], None] | None = None,
    say: Callable[[str], None] | None = None,
    trial_fn: TrialFn = run_trial,
) -> Evaluation:
    """Teach, start the LLM, run every trial of ``config``; see the module docstring.

    Args:
        llm: an endpoint to use as it is; None: ``shared_llm(**provider)``.
        keep_library: where to copy the library taught for this evaluation (it is taught afresh
            in a temporary folder, removed at the end).
        on_record: called with each finished trial (the progress bar).
        on_start: called once with the number of trials, before the first runs.
        say: progress messages (teaching, the server).
    """
    say = say or (lambda _m: None)
    t0 = time.perf_counter()
    # a person's commands need the taught skills of the tasks whose scenes they use with them
    learned_tasks = tuple(dict.fromkeys(c.task for c in config.commands if c.learned))
    ids = learned_tasks if config.commands else task_ids(config)
    meta: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix="llmhrc-eval-") as tmp:
        library: Path | None = None
        subtasks = teach_needed(ids)
        if subtasks:
            library = Path(tmp) / "taught.sqlite"
            taught = teach_library(library, subtasks, config.teach_seed, say)
            meta["taught skills"] = "; ".join(
                f"{k}: {', '.join(v.get('skills', [])) or 'not taught'}" for k, v in taught.items()
            )
        from llmhrc.planner.defaults import default_second_look

        with _llm(llm, provider or {}) as (endpoint, shots, name):
            say(f"planner LLM: {name}")
            settings = replace(
                config.settings,
                llm=endpoint,
                library=str(library) if library else None,
                shots=shots if config.settings.shots is None else config.settings.shots,
                second_look=default_second_look(config.settings.mode, config.settings.shots, shots),
            )
            specs = trial_specs(config, settings)
            if on_start:
                on_start(len(specs))
            if config.ray is not None:
                records = run_ray(specs, config.ray, workers=config.workers, timeout_s=config.trial_timeout_s,
                                  trial_fn=trial_fn, on_record=on_record)  # fmt: skip
            else:
                records = run_pool(specs, workers=config.workers or 1, timeout_s=config.trial_timeout_s,
                                   trial_fn=trial_fn, on_record=on_record)  # fmt: skip
        kept = None
        if keep_library is not None and library is not None and library.is_file():
            from llmhrc.skills.dmp_library import DMPLibrary

            with DMPLibrary.open(library, readonly=True) as taught:
                kept = taught.copy_to(keep_library)  # never a file copy of a WAL-mode database
    wall = time.perf_counter() - t0
    runner = f"Ray at {config.ray}" if config.ray is not None else f"{config.workers} worker process(es)"
    meta.update(
        {
            "planner LLM": name,
            "planner": f"{settings.mode} mode, {settings.shots} shot(s)"
            + (", a second look with examples" if settings.second_look else ""),
            "detector": settings.detector,
            "tasks": f"{len(config.commands)} commands of a command set" if config.commands else ", ".join(ids),
            "trials per task": config.trials,
            "Table II trials without HRC": config.without_hrc_trials,
            "seeds": f"{config.first_seed}…{config.first_seed + config.trials - 1} "
            f"(skills taught on seed {config.teach_seed})",
            "runner": runner,
            "per-trial timeout": f"{config.trial_timeout_s:g} s",
            "wall time": f"{wall:.0f} s",
        }
    )
    return Evaluation(records, meta, kept, wall)


@contextmanager
def _llm(llm: LLMEndpoint | None, provider: dict[str, Any]) -> Iterator[tuple[LLMEndpoint, int, str]]:
    if llm is not None:
        from llmhrc.planner.defaults import SHOTS_WITHOUT_ADAPTER

        yield llm, SHOTS_WITHOUT_ADAPTER, f"{llm.model} at {llm.base_url}"
        return
    with shared_llm(**provider) as got:
        yield got


# ---------------------------------------------------------------------------------------------- processes


def _new_pool(workers: int, context: str) -> ProcessPoolExecutor:
    """A pool of ``workers`` processes with one compute thread each.

    Spawned workers inherit this process's environment and import numpy before any initializer
    could run, so ``WORKER_ENV`` is set here, where not set already.
    """
    import multiprocessing as mp

    for k, v in WORKER_ENV.items():
        os.environ.setdefault(k, v)
    return ProcessPoolExecutor(workers, mp_context=mp.get_context(context))


def _kill_pool(pool: ProcessPoolExecutor) -> None:
    """Stop a pool now, running tasks included (``shutdown`` alone would wait for them).

    Uses the executor's private ``_processes`` (CPython 3.11 has no public way to end a running task).
    """
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for p in procs:
        if p.is_alive():
            p.kill()
    pool.shutdown(wait=False, cancel_futures=True)
    for p in procs:
        p.join(timeout=5)


@dataclass
class _Running:
    index: int
    started: float
    isolated: bool  # run alone to find out whether it is the one that crashes the pool


def run_pool(
    specs: Sequence[TrialSpec],
    *,
    workers: int = 2,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    trial_fn: TrialFn = run_trial,
    on_record: OnRecord | None = None,
    context: str = "spawn",
) -> list[TrialRecord]:
    """Run ``trial_fn`` on every spec in ``workers`` processes; one record per spec, in spec order.

    ``trial_fn`` must be importable by the workers (a module-level function).
    """
    if workers < 1:
        raise EvalError(f"workers must be at least 1, not {workers}")
    results: dict[int, TrialRecord] = {}
    pending: deque[int] = deque(range(len(specs)))
    suspects: deque[int] = deque()
    running: dict[Future[TrialRecord], _Running] = {}

    def finish(i: int, rec: TrialRecord) -> None:
        results[i] = rec
        if on_record:
            on_record(rec)

    def lost(i: int, failure: TrialFailure, detail: str, started: float) -> None:
        finish(i, TrialRecord.harness_failure(specs[i], failure, detail, time.monotonic() - started))

    pool = _new_pool(workers, context)
    try:
        while pending or suspects or running:
            if suspects:
                if not running:
                    i = suspects.popleft()
                    running[pool.submit(trial_fn, specs[i])] = _Running(i, time.monotonic(), True)
            else:
                while pending and len(running) < workers:
                    i = pending.popleft()
                    running[pool.submit(trial_fn, specs[i])] = _Running(i, time.monotonic(), False)
            deadline = min(r.started for r in running.values()) + timeout_s
            done, _ = wait(list(running), timeout=max(0.0, deadline - time.monotonic()), return_when=FIRST_COMPLETED)
            broken: list[_Running] = []
            for fut in done:
                r = running.pop(fut)
                try:
                    finish(r.index, fut.result())
                except BrokenProcessPool:
                    broken.append(r)
                except Exception as e:  # the spec or the record could not cross the process boundary
                    lost(r.index, TrialFailure.ERROR, f"{type(e).__name__}: {e}", r.started)
            if broken:
                # the pool is broken: every other in-flight trial fails with it (or has just finished)
                wait(list(running), timeout=RESTART_GRACE_S)
                for fut, r in list(running.items()):
                    del running[fut]
                    if fut.done() and fut.exception() is None:
                        finish(r.index, fut.result())
                    else:
                        broken.append(r)
                _kill_pool(pool)
                if len(broken) == 1:
                    r = broken[0]
                    lost(r.index, TrialFailure.WORKER_CRASHED, "the worker process died during the trial", r.started)
                else:  # which one crashed? run each again alone
                    suspects.extend(r.index for r in sorted(broken, key=lambda r: r.index))
                pool = _new_pool(workers, context)
                continue
            now = time.monotonic()
            expired = [(f, r) for f, r in running.items() if now - r.started >= timeout_s]
            if expired:
                for f, r in expired:
                    del running[f]
                    lost(r.index, TrialFailure.TIMEOUT, f"the trial ran past {timeout_s:g} s", r.started)
                for r in sorted(running.values(), key=lambda r: -r.index):  # innocent: run again first
                    (suspects if r.isolated else pending).appendleft(r.index)
                running.clear()
                _kill_pool(pool)
                pool = _new_pool(workers, context)
    finally:
        _kill_pool(pool)
    return [results[i] for i in range(len(specs))]


# ---------------------------------------------------------------------------------------------- Ray


def run_ray(
    specs: Sequence[TrialSpec],
    address: str = "local",
    *,
    workers: int | None = None,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    trial_fn: TrialFn = run_trial,
    on_record: OnRecord | None = None,
) -> list[TrialRecord]:
    """Run the trials as Ray tasks (one CPU each) at ``address``, or on a Ray started here (``local``).

    Ray stays offline: no usage statistics, no dashboard. A task whose worker dies is recorded as
    ``worker crashed``, one past ``timeout_s`` (from its start) is cancelled and recorded as ``timeout``.
    """
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    try:
        import ray
    except ImportError:
        raise EvalError("--ray needs Ray: pip install 'llmhrc[cluster]' (ray==2.60.0)") from None
    from ray.exceptions import RayError, WorkerCrashedError

    started_here = False
    if not ray.is_initialized():
        env = {"env_vars": {**WORKER_ENV, "RAY_USAGE_STATS_ENABLED": "0"}}
        if address in ("", "local"):
            ray.init(num_cpus=workers, include_dashboard=False, runtime_env=env, log_to_driver=False)
        else:
            ray.init(address=address, include_dashboard=False, runtime_env=env, log_to_driver=False)
        started_here = True
    try:
        slots = workers or max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(num_cpus=1, max_retries=0)(trial_fn)
        results: dict[int, TrialRecord] = {}
        pending: deque[int] = deque(range(len(specs)))
        running: dict[Any, _Running] = {}

        def finish(i: int, rec: TrialRecord) -> None:
            results[i] = rec
            if on_record:
                on_record(rec)

        while pending or running:
            while pending and len(running) < slots:
                i = pending.popleft()
                running[remote.remote(specs[i])] = _Running(i, time.monotonic(), False)
            deadline = min(r.started for r in running.values()) + timeout_s
            ready, _ = ray.wait(list(running), num_returns=1, timeout=max(0.0, deadline - time.monotonic()))
            for ref in ready:
                r = running.pop(ref)
                try:
                    finish(r.index, ray.get(ref))
                except WorkerCrashedError as e:
                    finish(r.index, _lost(specs[r.index], TrialFailure.WORKER_CRASHED, str(e), r.started))
                except RayError as e:
                    failure = TrialFailure.WORKER_CRASHED if "died" in str(e).lower() else TrialFailure.ERROR
                    finish(r.index, _lost(specs[r.index], failure, f"{type(e).__name__}: {e}"[:500], r.started))
            now = time.monotonic()
            for ref, r in list(running.items()):
                if now - r.started >= timeout_s:
                    del running[ref]
                    ray.cancel(ref, force=True)
                    finish(
                        r.index,
                        _lost(specs[r.index], TrialFailure.TIMEOUT, f"the trial ran past {timeout_s:g} s", r.started),
                    )
        return [results[i] for i in range(len(specs))]
    finally:
        if started_here:
            ray.shutdown()


def _lost(spec: TrialSpec, failure: TrialFailure, detail: str, started: float) -> TrialRecord:
    return TrialRecord.harness_failure(spec, failure, detail, time.monotonic() - started)
