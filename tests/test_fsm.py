"""The phase state machine: order, completion conditions, timeouts, aborts."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from contactplan.control.fsm import Observation, PhaseStateMachine
from contactplan.control.reference import segments
from contactplan.spec.project import load_task

TASK = Path(__file__).parent / "data" / "squat_task.yaml"


def _machine() -> PhaseStateMachine:
    task = load_task(TASK).task
    fsm = PhaseStateMachine(task, segments(task, [True] * (len(task.phases) - 1)))
    fsm.begin(0.0)
    return fsm


def _run(fsm: PhaseStateMachine, until: float, force: float, error: float = 0.0,
         tilt: float = 0.0) -> None:
    t = 0.0
    while t < until and not (fsm.finished or fsm.aborted):
        fsm.tick(Observation(t, error, tilt, {"l_foot": 900.0, "r_foot": force}))
        t += 0.01


def test_phases_are_entered_in_order_once_the_foot_carries_load() -> None:
    fsm = _machine()
    _run(fsm, 60.0, force=500.0)
    assert fsm.finished and fsm.aborted is None
    assert fsm.entered == ["stand", "foot_on_step"]
    events = [(e.phase, e.event) for e in fsm.events]
    assert events[0] == ("stand", "enter") and ("stand", "exit") in events


def test_a_foot_that_never_lands_times_out_with_the_reason() -> None:
    fsm = _machine()
    _run(fsm, 120.0, force=0.0)
    assert fsm.aborted is not None and "timed out" in fsm.aborted
    assert "r_foot carries 0 N" in fsm.aborted
    assert fsm.entered == ["stand"]


def test_tilt_aborts_immediately() -> None:
    fsm = _machine()
    _run(fsm, 5.0, force=500.0, tilt=1.0)
    assert fsm.aborted is not None and "tilt" in fsm.aborted


def test_a_transition_held_back_by_its_motions_still_times_out() -> None:
    fsm = _machine()
    t = 0.0
    while t < 120.0 and not (fsm.finished or fsm.aborted):
        if fsm.segment.kind == "transition":
            fsm.start = t  # an executor holding the motion clock (body never on its support)
        fsm.tick(Observation(t, 0.0, 0.0, {"l_foot": 900.0, "r_foot": 500.0}))
        t += 0.01
    assert fsm.aborted is not None and "before its motions finished" in fsm.aborted


WEIGHT = 1800.0  # [N]: a supporting foot must carry 2 % of it, 36 N, once expected to carry


def _run_supported(fsm: PhaseStateMachine, until: float, right: Callable[[float], float],
                   loaded: frozenset[str] = frozenset({"l_foot", "r_foot"}),
                   feet_share: float = 1.0) -> float:
    t = 0.0
    while t < until and not (fsm.finished or fsm.aborted):
        fsm.tick(Observation(t, 0.0, 0.0, {"l_foot": 900.0, "r_foot": right(t)}, loaded,
                             WEIGHT, feet_share))
        t = round(t + 0.01, 2)
    return t


def test_a_supporting_foot_that_loses_its_contact_stops_the_behaviour() -> None:
    fsm = _machine()
    stop = _run_supported(fsm, 20.0, lambda t: 20.0 if t >= 3.0 else 500.0)
    assert fsm.aborted is not None
    assert fsm.aborted.startswith("r_foot lost its contact: 20 N, below 36 N since 3.000 s")
    assert stop == 3.51  # the abort comes 0.5 s (support_lost_for) after the loss


def test_a_short_unloading_or_an_unloaded_swing_foot_is_not_a_lost_contact() -> None:
    fsm = _machine()
    _run_supported(fsm, 60.0, lambda t: 0.0 if 3.0 <= t < 3.45 else 500.0)  # 0.45 s only
    assert fsm.finished and fsm.aborted is None
    fsm = _machine()  # the feed-forward does not load the right foot: it may carry nothing
    _run_supported(fsm, 8.0, lambda t: 0.0, loaded=frozenset({"l_foot"}))
    assert fsm.aborted is None


def test_a_foot_lost_while_another_contact_carries_the_body_is_not_a_lost_support() -> None:
    """Seated on a hip that carries most of the body (the feed-forward puts 30 % of the weight
    on the feet), a foot lifted by the other leg's push is not a loss of support; with 60 %
    on the feet (`abort.support_feet_share` 0.5) it is."""
    fsm = _machine()
    _run_supported(fsm, 8.0, lambda t: 20.0 if t >= 3.0 else 500.0, feet_share=0.3)
    assert fsm.aborted is None
    fsm = _machine()
    stop = _run_supported(fsm, 8.0, lambda t: 20.0 if t >= 3.0 else 500.0, feet_share=0.6)
    assert fsm.aborted is not None and "r_foot lost its contact" in fsm.aborted and stop == 3.51


def test_the_lost_contact_check_can_be_switched_off() -> None:
    fsm = _machine()
    fsm.task = fsm.task.model_copy(update={
        "abort": fsm.task.abort.model_copy(update={"support_lost_below": None})})
    _run_supported(fsm, 8.0, lambda t: 0.0)
    assert fsm.aborted is None
