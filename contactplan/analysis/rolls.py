"""Feet that roll onto an edge while they carry load, from a run log's ground truth.

A loaded foot whose sole tilts up off its surface is carried by one edge: its centre of
pressure sits on that edge, the ankle can no longer hold the leg, and the body above pivots
about the edge. It is the first visible sign of a tip-over, often before the centre of mass
leaves the soles' outline, which is all a balance check on that outline sees.

From the emulator's sole corners on `/tf` and the foot force sensors, during each stretch a
foot carries at least the loaded threshold (`slides.load_threshold`): the surface it stands
on has the face normal, among those of the environment body it touches most
(`/contacts/truth`, the attached environment file; the world's z for the ground), nearest
to the sole's median normal over the stretch (that median itself without an environment).
The foot's *lift* is the height of its highest corner above its lowest along that normal:
zero for a sole flat on its surface, whatever the surface's slope. From the first instant
the sole lies flat (lift within `ON_EDGE`), a lift of `reported` or more is a roll; the tilt
of a touchdown, before the sole first settles, is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from contactplan.analysis.rundata import RunData, attached_environment, foot_specs
from contactplan.analysis.slides import loaded_soles

ROLL_REPORTED = 0.01  # [m] a tilt raising a corner less than this above the lowest is not reported
ON_EDGE = 0.003  # [m] corners within this of the lowest one's rise are the edge it stands on


@dataclass(frozen=True)
class Roll:
    """One foot's roll during one loaded stretch, which began at `start_s`: a corner first
    `reported` higher than the lowest at `first_s`, highest (`lift` [m]) at `worst_s`;
    `edge` names the corners still down then."""

    foot: str
    start_s: float
    first_s: float
    worst_s: float
    lift: float
    edge: tuple[str, ...]


def foot_rolls(run: RunData, reported: float = ROLL_REPORTED) -> list[Roll]:
    """Every loaded stretch of every foot in which its sole tilts by `reported` or more."""
    faces = surface_faces(run)
    links = {foot: link for foot, (link, _) in foot_specs(run).items()}
    out = []
    for sole in loaded_soles(run):
        foot, corners, t, xyz = sole.foot, sole.corners, sole.t, sole.xyz
        for start, stop in sole.stretches:
            points = xyz[:, start:stop]
            normal = _surface_normal(_sole_normals(points), faces.get(
                _touched_most(run, links.get(foot, foot), t[start], t[stop - 1])))
            rise = points @ normal  # (corners, samples) heights along the surface normal
            tilt = rise.max(axis=0) - rise.min(axis=0)
            flat = np.flatnonzero(tilt <= ON_EDGE)
            if not len(flat):
                continue
            tilt[:flat[0]] = 0.0  # the touchdown's tilt, before the sole first lies flat
            k = int(np.argmax(tilt))
            if tilt[k] < reported:
                continue
            first = int(np.argmax(tilt >= reported))
            low = rise[:, k].min()
            edge = tuple(c for c, r in zip(corners, rise[:, k], strict=True) if r - low <= ON_EDGE)
            out.append(Roll(foot, float(t[start]), float(t[start + first]),
                            float(t[start + k]), float(tilt[k]), edge))
    out.sort(key=lambda r: r.first_s)
    return out


def surface_faces(run: RunData) -> dict[str, np.ndarray]:
    """Environment body (and `ground`) -> (k, 3) unit normals of its faces, from the attached
    environment file (only `ground` without one)."""
    faces: dict[str, np.ndarray] = {"ground": np.array([[0.0, 0.0, 1.0]])}
    environment = attached_environment(run)
    if environment is None:
        return faces
    for body in environment.bodies:
        turn = np.asarray(pin.rpy.rpyToMatrix(*body.rpy))
        faces[body.name] = np.concatenate([turn.T, -turn.T])  # +-x, +-y, +-z face normals
    return faces


def _touched_most(run: RunData, link: str, start: float, end: float) -> str | None:
    """The body `link` pressed on with the largest summed force between `start` and `end`."""
    totals: dict[str, float] = {}
    for time, touches in run.contacts:
        if start <= time <= end:
            for touch in touches:
                if touch.link == link:
                    body = touch.body.split(".")[0]
                    totals[body] = totals.get(body, 0.0) + touch.normal_force
    return max(totals, key=lambda b: totals[b]) if totals else None


def _sole_normals(points: np.ndarray) -> np.ndarray:
    """(n, 3) unit normals of the sole plane through its corners (corners, n, 3), upward."""
    centred = points - points.mean(axis=0)
    # the plane's normal: the smallest singular direction of each sample's corner spread
    _, _, vt = np.linalg.svd(np.transpose(centred, (1, 0, 2)))
    normals = vt[:, -1]
    return normals * np.where(normals[:, 2:3] < 0.0, -1.0, 1.0)


def _surface_normal(sole_normals: np.ndarray, faces: np.ndarray | None) -> np.ndarray:
    """The face normal nearest to the stretch's median sole normal (that median without
    faces)."""
    median = np.median(sole_normals, axis=0)
    median /= np.linalg.norm(median)
    if faces is None or not len(faces):
        return median
    return faces[int(np.argmax(faces @ median))]
