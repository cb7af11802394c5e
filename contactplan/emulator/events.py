"""Timed events applied inside the emulator's physics step: pushes and contact losses.

Bullet clears external forces after every step, so a push is re-applied at each step of its
window; a contact loss switches collision pairs off at its first step and on again after its
last. Windows are counted in whole physics steps from the start, so they do not drift.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from contactplan.emulator.faults import ContactLoss, Push


@dataclass(frozen=True)
class _PushWindow:
    first: int  # step index of the first pushed step
    last: int  # exclusive
    link: int  # PyBullet link index (-1: base)
    force: tuple[float, float, float]


@dataclass(frozen=True)
class _LossWindow:
    first: int
    last: int
    pairs: list[tuple[int, int]]  # (robot link index, environment body id)


def _steps(time: float, duration: float, dt: float) -> tuple[int, int]:
    first = int(round(time / dt))
    return first, first + max(1, int(round(duration / dt)))


class EventSchedule:
    """Pushes and contact losses of one run, resolved to link indices and step windows."""

    def __init__(self, cid: int, robot: int, dt: float) -> None:
        self.cid = cid
        self.robot = robot
        self.dt = dt
        self.pushes: list[_PushWindow] = []
        self.losses: list[_LossWindow] = []

    def add_push(self, push: Push, link: int) -> None:
        first, last = _steps(push.time, push.duration, self.dt)
        self.pushes.append(_PushWindow(first, last, link, tuple(map(float, push.force))))

    def add_loss(self, loss: ContactLoss, links: list[int], bodies: list[int]) -> None:
        first, last = _steps(loss.time, loss.duration, self.dt)
        pairs = [(link, body) for link in links for body in bodies]
        self.losses.append(_LossWindow(first, last, pairs))

    def before_step(self, step: int) -> None:
        """Apply whatever is due during physics step `step` (0-based)."""
        for push in self.pushes:
            if push.first <= step < push.last:
                self._apply_push(push)
        for loss in self.losses:
            if step == loss.first:
                self._collide(loss.pairs, False)
            elif step == loss.last:
                self._collide(loss.pairs, True)

    def _apply_push(self, push: _PushWindow) -> None:
        if push.link < 0:
            at = p.getBasePositionAndOrientation(self.robot, physicsClientId=self.cid)[0]
        else:
            at = p.getLinkState(self.robot, push.link, physicsClientId=self.cid)[0]
        p.applyExternalForce(
            self.robot,
            push.link,
            push.force,
            list(np.asarray(at)),
            p.WORLD_FRAME,
            physicsClientId=self.cid,
        )

    def _collide(self, pairs: list[tuple[int, int]], enable: bool) -> None:
        for link, body in pairs:
            p.setCollisionFilterPair(
                self.robot, body, link, -1, int(enable), physicsClientId=self.cid
            )
