"""Atlas standing on flat ground: the first phase of tests/data/squat_task.yaml, planned, with
its hold lengthened (for emulator tests that need a robot standing still for a while)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from contactplan.plan.planner import plan_task
from contactplan.spec.project import LoadedTask, load_task

TASK = Path(__file__).resolve().parent / "data" / "squat_task.yaml"


def standing_squat(hold: float) -> tuple[LoadedTask, dict]:
    """The squat task with its standing phase held `hold` seconds, and its plan."""
    loaded = load_task(TASK)
    phases = list(loaded.task.phases)
    phases[0] = phases[0].model_copy(update={"hold": hold})
    loaded = dataclasses.replace(loaded, task=loaded.task.model_copy(update={"phases": phases}))
    plan, _ = plan_task(loaded, workers=1)
    return loaded, plan
