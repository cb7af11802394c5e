"""The generic phase state machine: a linear sequence of holds and transitions.

It enters the task's phases in order, runs each transition's motions, waits for the
transition's completion conditions, and stops in a safe hold with a reason on a timeout or an
abnormal situation (tracking error, tilt, a supporting foot that lost its contact). It knows
phases only by the task file's names.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from contactplan.control.reference import Segment
from contactplan.spec.task import TaskSpec


@dataclass
class PhaseEvent:
    time: float
    phase: str
    event: str  # enter, exit, abort
    reason: str = ""


@dataclass
class Observation:
    """What the state machine looks at each tick (from sensors and the estimator only)."""

    time: float
    tracking_error: float  # |desired pelvis - estimated pelvis| [m]
    tilt: float  # pelvis tilt from vertical [rad]
    foot_forces: dict[str, float]  # upward force per foot [N]
    # feet in support that the feed-forward's force distribution loads with at least
    # `abort.support_expected` of the weight this tick (they must carry)
    loaded_supports: frozenset[str] = frozenset()
    weight: float = 0.0  # the robot's weight [N] (0: the lost-contact check is off)
    # the share of the weight the feed-forward puts on the feet together this tick
    feet_share: float = 1.0


@dataclass
class PhaseStateMachine:
    """Advances through `segments`; call `tick` once per control period."""

    task: TaskSpec
    segments: list[Segment]
    index: int = 0
    start: float = 0.0  # origin of the segment's motion clock (may be held back by the executor)
    entered_at: float = 0.0  # when the segment began, for timeouts
    done_since: float | None = None
    aborted: str | None = None
    finished: bool = False
    events: list[PhaseEvent] = field(default_factory=list)
    entered: list[str] = field(default_factory=list)
    unloaded_since: dict[str, float] = field(default_factory=dict)  # foot -> lost since [s]

    @property
    def segment(self) -> Segment:
        return self.segments[self.index]

    def begin(self, time: float) -> None:
        self.start = time
        self.entered_at = time
        self._enter(time, self.segment.phase)

    def _enter(self, time: float, phase: int) -> None:
        name = self.task.phases[phase].name
        self.entered.append(name)
        self.events.append(PhaseEvent(time, name, "enter"))

    def local_time(self, time: float) -> float:
        return time - self.start

    def tick(self, obs: Observation) -> list[PhaseEvent]:
        """Check conditions, maybe advance; returns the events of this tick."""
        if self.finished or self.aborted:
            return []
        before = len(self.events)
        segment = self.segment
        transition = segment.transition
        limits = transition.done_when if transition else None
        phase_name = self.task.phases[segment.phase].name
        abort_spec = self.task.abort
        if obs.tilt > abort_spec.tilt_above:
            self._abort(obs.time, phase_name, f"pelvis tilt {obs.tilt:.2f} rad exceeds "
                                              f"{abort_spec.tilt_above:.2f} rad")
        elif obs.tracking_error > abort_spec.tracking_error_above:
            self._abort(obs.time, phase_name, f"pelvis tracking error {obs.tracking_error:.3f} m "
                                              f"exceeds {abort_spec.tracking_error_above:.3f} m")
        elif (lost := self._lost_support(obs)) is not None:
            foot, since = lost
            self._abort(obs.time, phase_name,
                        f"{foot} lost its contact: {obs.foot_forces.get(foot, 0.0):.0f} N, below "
                        f"{abort_spec.support_lost_below * obs.weight:.0f} N since {since:.3f} s, "
                        f"where the feed-forward loads it with more than "
                        f"{abort_spec.support_expected * obs.weight:.0f} N")
        elif segment.kind == "hold":
            if self.local_time(obs.time) >= segment.duration:
                self._advance(obs.time)
        else:
            assert transition is not None and limits is not None
            elapsed = self.local_time(obs.time)
            if elapsed < segment.duration and obs.time - self.entered_at >= transition.timeout:
                # the motions themselves did not finish in time (e.g. the body never reached
                # its support pose, so the contact it leans on was never lifted)
                self._abort(obs.time, phase_name,
                            f"transition to '{transition.to}' timed out after "
                            f"{transition.timeout:.0f} s before its motions finished "
                            f"(tracking error {obs.tracking_error:.3f} m)")
            elif elapsed >= segment.duration:
                ok = obs.tracking_error <= limits.tracking_error_below and all(
                    obs.foot_forces.get(foot, 0.0) >= value
                    for foot, value in limits.force_above.items())
                if not ok:
                    self.done_since = None
                elif self.done_since is None:
                    self.done_since = obs.time
                if self.done_since is not None and obs.time - self.done_since >= limits.settle:
                    self._advance(obs.time)
                elif obs.time - self.entered_at >= transition.timeout:
                    missing = [f"{foot} carries {obs.foot_forces.get(foot, 0.0):.0f} N < {v:.0f} N"
                               for foot, v in limits.force_above.items()
                               if obs.foot_forces.get(foot, 0.0) < v]
                    if obs.tracking_error > limits.tracking_error_below:
                        missing.append(f"tracking error {obs.tracking_error:.3f} m")
                    self._abort(obs.time, phase_name,
                                f"transition to '{transition.to}' timed out after "
                                f"{transition.timeout:.0f} s ({'; '.join(missing)})")
        return self.events[before:]

    def _lost_support(self, obs: Observation) -> tuple[str, float] | None:
        """(foot, since when) for a supporting foot that should carry and has measured almost
        nothing for `abort.support_lost_for` seconds, while the feet are meant to carry the
        body (`abort.support_feet_share`); None otherwise."""
        spec = self.task.abort
        if spec.support_lost_below is None or obs.weight <= 0.0 or \
                obs.feet_share < spec.support_feet_share:  # another contact carries the body
            self.unloaded_since.clear()
            return None
        floor = spec.support_lost_below * obs.weight
        for foot in list(self.unloaded_since):
            if foot not in obs.loaded_supports or obs.foot_forces.get(foot, 0.0) >= floor:
                del self.unloaded_since[foot]
        for foot in sorted(obs.loaded_supports):
            if obs.foot_forces.get(foot, 0.0) < floor:
                since = self.unloaded_since.setdefault(foot, obs.time)
                if obs.time - since >= spec.support_lost_for:
                    return foot, since
        return None

    def _advance(self, time: float) -> None:
        segment = self.segment
        self.done_since = None
        if self.index + 1 >= len(self.segments):
            self.finished = True
            self.events.append(PhaseEvent(time, self.task.phases[segment.phase].name, "exit",
                                          "behaviour complete"))
            return
        self.index += 1
        self.start = time
        self.entered_at = time
        if segment.kind == "transition":
            self.events.append(PhaseEvent(time, self.task.phases[segment.phase].name, "exit"))
            self._enter(time, self.segment.phase)

    def _abort(self, time: float, phase: str, reason: str) -> None:
        self.aborted = reason
        self.events.append(PhaseEvent(time, phase, "abort", reason))
