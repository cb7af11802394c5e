"""A supporting foot that really loses its contact stops the behaviour, on the emulator.

Atlas stands on flat ground (the first phase of tests/data/squat_task.yaml, held 4 s after the
1 s settle). At 2.0 s the emulator switches off the collisions between the right foot and the
ground for 1.5 s (a fault only the emulator knows: the ground is not there). The controller
sees it through the right foot's force sensor alone. The oracle is the emulator's ground
truth in the log: the ground carries the right foot until the loss and not after, and the
behaviour stops
with a lost contact, naming the foot, 0.5 s (`abort.support_lost_for`) after the loss; the
nominal stand, with the same check on, does not stop. About 15 s of CPU.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from squat_stand import standing_squat

from contactplan.emulator.faults import ContactLoss, Faults
from contactplan.log.reader import read_messages
from contactplan.run import execute
from contactplan.spec.project import LoadedTask

LOSS_AT = 2.0  # [s]
HOLD = 4.0  # [s] the standing phase, after the 1 s settle


@pytest.fixture(scope="module")
def standing() -> tuple[LoadedTask, dict]:
    return standing_squat(HOLD)


def test_a_foot_whose_ground_vanishes_is_a_lost_contact(standing: tuple[LoadedTask, dict],
                                                        tmp_path: Path) -> None:
    loaded, plan = standing
    loss = ContactLoss(point="r_foot", body="ground", time=LOSS_AT, duration=1.5)
    _, result = execute(loaded, plan, tmp_path, max_time=1.0 + HOLD,
                        faults=Faults(contact_losses=[loss]))
    assert result.aborted is not None and result.aborted.startswith("r_foot lost its contact")
    abort = next(e for e in result.events if e.event == "abort")
    # the sensor reads below 2 % of the weight within a few ticks of the loss, the abort
    # follows 0.5 s later; not the tilt or the tracking limit first
    assert LOSS_AT + 0.5 <= abort.time <= LOSS_AT + 0.6
    # ground truth: the right foot stood on the ground until the loss and not after it (as it
    # sinks its side brushes the step next to it, which pushes it sideways, not up)
    on_ground = {t: sum(c["normal_force"] for c in m["contacts"]
                        if c["link"] == "r_foot" and c["body"] == "ground")
                 for _, t, m in read_messages(tmp_path / "run.mcap", topics=["/contacts/truth"])}
    assert all(force > 500.0 for t, force in on_ground.items() if 1.0 <= t < LOSS_AT)
    assert all(force == 0.0 for t, force in on_ground.items()
               if LOSS_AT + 0.01 <= t <= abort.time)


def test_the_nominal_stand_keeps_its_contacts(standing: tuple[LoadedTask, dict],
                                              tmp_path: Path) -> None:
    loaded, plan = standing
    _, result = execute(loaded, plan, tmp_path, max_time=1.0 + HOLD)
    assert result.aborted is None or "lost its contact" not in result.aborted
