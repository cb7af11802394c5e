"""Feet that slide while they carry load, from a run log's ground truth.

A loaded foot that slides is the first visible sign of a stance the controller fights: the
legs squeeze the feet apart (or together) harder than friction holds, the pelvis estimate
drifts by as much (a foot is its reference point), and a lightly loaded foot that slides
during a release lets the body tip. The log has what it takes: the emulator's link poses
(`/tf`, every sole corner among them) and the foot force sensors (`/sensors/foot_ft`).

A foot *slides* when even its least-moving sole corner moves horizontally: a foot rolling
onto its toe or heel edge keeps that edge's corners in place and is not a slide. Each
stretch of time a foot carries at least `min_force` is measured from where the foot was at
its start.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from contactplan.analysis.rundata import RunData, foot_specs, robot_weight

LOAD_SHARE = 0.05  # of the robot's weight: a foot carrying less is not standing on anything
MIN_LOAD = 50.0  # [N] the same when the log does not give the robot's mass
SLIDE_REPORTED = 0.01  # [m] a corner displacement smaller than this is not reported


@dataclass(frozen=True)
class Slide:
    """One foot's slide during one loaded stretch, which began at `start_s`: its
    least-moving corner first `reported` away at `first_s`, farthest (`distance` [m]) at
    `end_s`, the foot carrying at least `min_force` [N] all the while."""

    foot: str
    start_s: float
    first_s: float
    end_s: float
    distance: float
    min_force: float


def sole_corners(run: RunData) -> dict[str, list[str]]:
    """Each foot's sole corner frames, from the robot file the run attached (none if the
    log has no robot file with feet)."""
    return {foot: corners for foot, (_, corners) in foot_specs(run).items()}


def load_threshold(run: RunData) -> float:
    """Upward force above which a foot counts as loaded [N]."""
    weight = robot_weight(run)
    return MIN_LOAD if weight is None else LOAD_SHARE * weight


@dataclass(frozen=True)
class LoadedSole:
    """One foot's sole corners over a log (`/tf`): `t` (n,), `xyz` (corners, n, 3), and the
    [start, stop) index ranges in which the foot carries at least the loaded threshold."""

    foot: str
    corners: list[str]
    t: np.ndarray
    xyz: np.ndarray
    load: np.ndarray
    stretches: list[tuple[int, int]]


def loaded_soles(run: RunData) -> Iterator[LoadedSole]:
    """Each foot whose force sensor and sole corners are all logged, with its loaded stretches."""
    threshold = load_threshold(run)
    for foot, corners in sole_corners(run).items():
        force = run.foot_forces.get(foot)
        if force is None or not len(force) or not corners:
            continue
        if not all(c in run.frame_positions and len(run.frame_positions[c]) for c in corners):
            continue
        t = run.frame_positions[corners[0]].t
        if any(len(run.frame_positions[c].t) != len(t) for c in corners):
            continue
        xyz = np.stack([run.frame_positions[c].v for c in corners])  # (corners, n, 3)
        load = np.interp(t, force.t, force.v[:, 0])
        loaded = np.isfinite(load) & (load >= threshold) & np.all(np.isfinite(xyz), axis=(0, 2))
        yield LoadedSole(foot, corners, t, xyz, load, stretches(loaded))


def foot_slides(run: RunData, reported: float = SLIDE_REPORTED) -> list[Slide]:
    """Every loaded stretch of every foot in which its sole slides by `reported` or more."""
    out = []
    for sole in loaded_soles(run):
        xy, t, load = sole.xyz[:, :, :2], sole.t, sole.load
        for start, stop in sole.stretches:
            moved = np.linalg.norm(xy[:, start:stop] - xy[:, start:start + 1], axis=2).min(axis=0)
            k = int(np.argmax(moved))
            if moved[k] >= reported:
                first = int(np.argmax(moved >= reported))
                out.append(Slide(sole.foot, float(t[start]), float(t[start + first]),
                                 float(t[start + k]), float(moved[k]),
                                 float(load[start:stop].min())))
    out.sort(key=lambda s: s.start_s)
    return out


def stretches(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) index ranges where `mask` holds."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]
