"""Trials of the paper's own motion sequences on the simulator's true state (``sim run-sequence``)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass

from llmhrc.core.camera import CameraFrame
from llmhrc.robot.sim.robot import SimConfig, SimHSR
from llmhrc.robot.sim.tasks import TASKS
from llmhrc.robot.sim.truth import true_scene
from llmhrc.runtime.sequence import CallRecord, run_subtasks
from llmhrc.skills.dmp_library import DMPLibrary, StoredSkill
from llmhrc.skills.templates import paper_plan


@dataclass(frozen=True)
class TrialResult:
    """One seed of one task."""

    task: str
    seed: int
    success: bool
    reason: str  # why the goal does not hold ("" on success)
    failed_call: str  # the first motion call that failed ("" if none)
    failure: str  # its failure category
    calls: int
    sim_seconds: float
    wall_seconds: float

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def run_reference_trial(
    task_id: str,
    seed: int,
    *,
    config: SimConfig | None = None,
    on_call: Callable[[CallRecord], None] | None = None,
    on_frame: Callable[[CameraFrame], None] | None = None,
    skills: Mapping[str, StoredSkill] | None = None,
) -> TrialResult:
    """Run the paper's sequence for ``task_id`` on scene ``seed`` and check the goal.

    ``skills`` (e.g. ``library_skills(library)``): taught skills by name; where the task has them,
    its sequence uses them (``dmp_publish``) instead of the basic motion functions.
    """
    task = TASKS[task_id]
    t0 = time.perf_counter()
    with SimHSR(task.scene_spec(seed), config) as robot:
        if on_frame is not None:
            robot.on_frame.append(on_frame)
        learned = [s.to_learned() for s in (skills or {}).values()]
        plan = paper_plan(task_id, true_scene(robot.world), learned)
        seq = run_subtasks(
            robot, list(plan.subtasks), lambda: true_scene(robot.world), on_call=on_call, skills=skills or {}
        )
        robot.settle(0.5)
        ok, why = task.success(robot.world)
        ff = seq.first_failure
        return TrialResult(
            task=task_id,
            seed=seed,
            success=ok,
            reason=why,
            failed_call=str(ff.call) if ff else "",
            failure=(ff.result.failure.value if ff and ff.result.failure else ""),
            calls=len(seq.records),
            sim_seconds=round(robot.time, 2),
            wall_seconds=round(time.perf_counter() - t0, 3),
        )


def library_skills(library: DMPLibrary) -> dict[str, StoredSkill]:
    """Every skill of a DMP library by name, loaded once for many trials."""
    return {s.name: s for s in library.skills()}
