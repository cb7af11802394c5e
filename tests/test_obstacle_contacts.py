"""A run says which obstacles the robot pressed on, and a task may forbid it (run.py).

Atlas stands on flat ground (the first phase of tests/data/squat_task.yaml, held 2 s after
the 1 s settle), its left sole on a 3 mm slab that the environment marks `obstacle: true`
(the plan was made without it). The left foot's weight then rests on an obstacle: the run's
summary lists the pair with about half the weight, and with `success.obstacle_force_max` the
run fails naming it. The oracle is the log: the replay, reading `/contacts/truth` and the
attached environment file on its own, finds the same pair and the same peak force. The
nominal scene has no obstacle and none is listed. About 10 s of CPU.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from squat_stand import standing_squat

from contactplan.analysis.summary import summarize
from contactplan.run import execute, judge_success
from contactplan.spec.project import LoadedTask, load_task

HOLD = 2.0  # [s] the standing phase, after the 1 s settle
DATA = Path(__file__).resolve().parent / "data"
SLAB = ("  - {name: slab, shape: box, size: [0.4, 0.25, 0.003], position: [0.03, 0.12, 0.0015],"
        " obstacle: true}\n")


@pytest.fixture(scope="module")
def standing() -> tuple[LoadedTask, dict]:
    return standing_squat(HOLD)


def _on_slab(loaded: LoadedTask, folder: Path, force_max: float) -> LoadedTask:
    """The task's files with the slab added to the environment and the obstacle criterion
    set (written out: the run attaches the files, and the replay reads them there); the
    standing phase held as in `standing`."""
    env = (DATA / "flat_ground.yaml").read_text().replace("bodies:\n", "bodies:\n" + SLAB, 1)
    (folder / "flat_ground.yaml").write_text(env)
    task = (DATA / "squat_task.yaml").read_text()
    task = task.replace("robot: ../../robots", f"robot: {DATA.parents[1]}/robots")
    assert "success:\n" in task
    task = task.replace("success:\n", f"success:\n  obstacle_force_max: {force_max}\n", 1)
    (folder / "squat_task.yaml").write_text(task)
    slabbed = load_task(folder / "squat_task.yaml")
    assert any(b.name == "slab" and b.obstacle for b in slabbed.environment.bodies)
    phases = list(slabbed.task.phases)
    phases[0] = phases[0].model_copy(update={"hold": loaded.task.phases[0].hold})
    return dataclasses.replace(slabbed, task=slabbed.task.model_copy(update={"phases": phases}))


def test_a_foot_on_an_obstacle_is_listed_and_fails_a_task_that_forbids_it(
        standing: tuple[LoadedTask, dict], tmp_path: Path) -> None:
    loaded, plan = standing
    on_slab = _on_slab(loaded, tmp_path, 100.0)
    summary, result = execute(on_slab, plan, tmp_path / "run", max_time=1.0 + HOLD)
    # it stands (3 mm under one foot) until the time budget cuts the task short
    assert result.aborted == "the behaviour did not finish within its time budget"
    [touch] = summary.obstacle_contacts
    assert (touch["link"], touch["body"]) == ("l_foot", "slab")
    assert touch["first_s"] < 0.05 and touch["duration_s"] > 0.9 * (1.0 + HOLD)
    assert 500.0 < touch["peak_force"] < 2000.0  # about half of Atlas's 1.7 kN, and a touchdown
    # judged as a completed run would be: the obstacle fails it, before the end state
    completed = dataclasses.replace(result, aborted=None,
                                    phases_entered=[p.name for p in loaded.task.phases])
    ok, reason = judge_success(on_slab, None, completed, 0.0, None, summary.obstacle_contacts)
    assert not ok and reason.startswith("l_foot pressed on slab (an obstacle) with ")
    replay = summarize(tmp_path / "run" / "run.mcap")
    slab = [c for c in replay["unplanned_contacts"] if c["body"] == "slab"]
    assert [(c["link"], c["obstacle"]) for c in slab] == [("l_foot", True)]
    assert slab[0]["peak_force"] == pytest.approx(touch["peak_force"])


def test_the_nominal_stand_touches_no_obstacle(standing: tuple[LoadedTask, dict],
                                              tmp_path: Path) -> None:
    loaded, plan = standing
    summary, _ = execute(loaded, plan, tmp_path, max_time=1.0 + HOLD)
    assert summary.obstacle_contacts == []
