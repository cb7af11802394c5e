"""Where the real centre of mass is over the feet, from a run log's ground truth.

A quasi-static behaviour falls off its feet when its centre of mass leaves their support
polygon; the pelvis tracking error, the abort reason and the contact list all say so only
later, once the body has tipped. The log has what it takes to see it first: the emulator's
pelvis pose (`/truth/base`) and the measured joints (`/joint_states`) give the configuration,
the URDF the run attached gives the masses, the sole corners on `/tf` give the support, the
foot force sensors say which feet carry load and `/contacts/truth` whether anything else
does. On every `/tf` sample where the feet alone carry the robot, the horizontal centre of
mass is compared with the convex hull of the loaded feet's sole corners.

The check is static: a body that walks or swings its centre of mass past the edge on purpose
is not falling. For the slow, contact-rich motions this framework plans it is the first sign
of a fall. In a campaign the emulator's masses are perturbed and the attached URDF is the
nominal one: the centre of mass is then off by the perturbation (millimetres for the default
randomization).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.spatial import ConvexHull, QhullError

from contactplan.analysis.rundata import G, RunData, foot_specs, is_urdf
from contactplan.analysis.slides import LOAD_SHARE

OTHER_CONTACT_SHARE = 0.02  # of the weight: another link pressing more is part of the support
FEET_SHARE = 0.8  # of the weight: feet carrying less are not what holds the body up
REPORTED = 0.01  # [m] a centre of mass outside its support by less than this is not reported
MIN_SEPARATION = 0.5  # [s] outside stretches closer than this are one event
MIN_SAMPLES = 2  # a single /tf sample outside (a contact flickering off) is not reported


@dataclass(frozen=True)
class Overhang:
    """One stretch on the feet alone with the centre of mass outside their support: first
    `reported` outside at `start_s`, farthest (`distance` [m], in the horizontal direction
    `direction`) at `worst_s`, back inside (or the stance ended) at `end_s`; `feet` carried
    the body."""

    start_s: float
    worst_s: float
    end_s: float
    distance: float
    direction: tuple[float, float]
    feet: tuple[str, ...]


@dataclass(frozen=True)
class BalanceTrack:
    """The centre of mass against the feet's support on every `/tf` sample `t`: `com` (n, 3)
    [m], `margin` (n,) [m], positive inside the support, negative outside, NaN where the feet
    do not carry the body alone (or the log lacks what the sample needs)."""

    t: np.ndarray
    com: np.ndarray
    margin: np.ndarray
    feet: list[tuple[str, ...]]


def mass_model(run: RunData) -> pin.Model | None:
    """The robot's floating-base model from the URDF the run attached (None without one)."""
    for attachment in reversed(run.attachments):
        if is_urdf(attachment):
            try:
                return pin.buildModelFromXML(attachment.data.decode(), pin.JointModelFreeFlyer())
            except (RuntimeError, ValueError, UnicodeDecodeError):
                return None
    return None


def signed_margin(point: np.ndarray, polygon: np.ndarray) -> tuple[float, np.ndarray]:
    """Distance of a 2-D point to the boundary of the convex hull of `polygon` (k, 2),
    positive inside, negative outside, and the horizontal unit direction from the nearest
    boundary point outwards (NaN and zero for a hull of no area)."""
    try:
        hull = ConvexHull(polygon)
    except (QhullError, ValueError):  # fewer than three points, or all on a line
        return float("nan"), np.zeros(2)
    ring = polygon[hull.vertices]  # counterclockwise in 2-D
    best, direction = np.inf, np.zeros(2)
    for a, b in zip(ring, np.roll(ring, -1, axis=0), strict=True):
        edge = b - a
        s = float(np.clip((point - a) @ edge / (edge @ edge), 0.0, 1.0))
        gap = point - (a + s * edge)
        if (d := float(np.linalg.norm(gap))) < best:
            best = d
            normal = np.array([edge[1], -edge[0]]) / np.linalg.norm(edge)
            direction = gap / d if d > 1e-12 else normal
    inside = bool(np.all(hull.equations[:, :2] @ point + hull.equations[:, 2] <= 0.0))
    if inside:
        direction = -direction if best > 1e-12 else direction
        return best, direction
    return -best, direction


def balance_track(run: RunData) -> BalanceTrack | None:
    """The centre of mass over the feet on every `/tf` sample; None when the log lacks the
    URDF, the robot file's feet, the truth base, the joints or the sole corners."""
    model = mass_model(run)
    feet = foot_specs(run)
    js = run.joint_states
    if model is None or not feet or js is None or not len(run.truth_position) or not len(js.t):
        return None
    corners = {foot: c for foot, (_, c) in feet.items()
               if c and all(name in run.frame_positions for name in c)}
    if not corners:
        return None
    t = run.frame_positions[next(iter(corners.values()))[0]].t
    corners = {foot: c for foot, c in corners.items()
               if all(len(run.frame_positions[name].t) == len(t) for name in c)}
    data = model.createData()
    rows = {name: model.joints[model.getJointId(name)].idx_q for name in js.names
            if model.existJointName(name) and model.joints[model.getJointId(name)].nq == 1}
    columns = [js.names.index(name) for name in rows]
    indices = list(rows.values())
    weight = pin.computeTotalMass(model) * G
    threshold = LOAD_SHARE * weight
    foot_links = {link for link, _ in feet.values()}
    contact_t = np.array([c[0] for c in run.contacts])
    com = np.full((len(t), 3), np.nan)
    margin = np.full(len(t), np.nan)
    stance: list[tuple[str, ...]] = []
    for k, tk in enumerate(t):
        i = min(int(np.searchsorted(run.truth_position.t, tk)), len(run.truth_position.t) - 1)
        j = min(int(np.searchsorted(js.t, tk)), len(js.t) - 1)
        q = pin.neutral(model)
        q[:3] = run.truth_position.v[i]
        quat = run.truth_orientation.v[i]
        if not np.all(np.isfinite(quat)) or not np.all(np.isfinite(q[:3])):
            stance.append(())
            continue
        q[3:7] = quat / np.linalg.norm(quat)
        q[indices] = js.position[j, columns]
        if not np.all(np.isfinite(q)):
            stance.append(())
            continue
        com[k] = pin.centerOfMass(model, data, q)
        loaded = tuple(foot for foot in corners
                       if foot in run.foot_forces and len(run.foot_forces[foot])
                       and _at(run.foot_forces[foot].t, run.foot_forces[foot].v[:, 0], tk)
                       >= threshold)
        stance.append(loaded)
        carried = sum(_at(run.foot_forces[f].t, run.foot_forces[f].v[:, 0], tk) for f in loaded)
        if carried < FEET_SHARE * weight or _other_support(
                run, contact_t, tk, foot_links, OTHER_CONTACT_SHARE * weight):
            continue
        polygon = np.array([run.frame_positions[c].v[k, :2]
                            for foot in loaded for c in corners[foot]])
        if np.all(np.isfinite(polygon)):
            margin[k], _ = signed_margin(com[k, :2], polygon)
    return BalanceTrack(t, com, margin, stance)


def _at(t: np.ndarray, v: np.ndarray, time: float) -> float:
    """The sample of `v` at or just after `time` (the last one after the end)."""
    return float(v[min(int(np.searchsorted(t, time)), len(t) - 1)])


def _other_support(run: RunData, contact_t: np.ndarray, time: float, foot_links: set[str],
                   limit: float) -> bool:
    """Does a link other than a foot press on something with more than `limit` [N] at the
    `/contacts/truth` sample nearest `time`? (True when the log has no contacts there.)"""
    if not len(contact_t):
        return True
    k = int(np.searchsorted(contact_t, time))
    if k == len(contact_t) or (k > 0 and time - contact_t[k - 1] < contact_t[k] - time):
        k -= 1
    return any(touch.link not in foot_links and touch.normal_force > limit
               for touch in run.contacts[k][1])


def overhangs(track: BalanceTrack, run: RunData, reported: float = REPORTED) -> list[Overhang]:
    """Every stretch on the feet alone where the centre of mass is `reported` or more outside
    their support for `MIN_SAMPLES` samples or more (stretches less than `MIN_SEPARATION`
    apart are one)."""
    outside = np.flatnonzero(np.nan_to_num(track.margin, nan=np.inf) <= -reported)
    if not len(outside):
        return []
    groups: list[list[int]] = [[int(outside[0])]]
    for k in outside[1:]:
        if track.t[k] - track.t[groups[-1][-1]] <= MIN_SEPARATION:
            groups[-1].append(int(k))
        else:
            groups.append([int(k)])
    feet = foot_specs(run)
    corners = {foot: c for foot, (_, c) in feet.items()}
    out = []
    for group in groups:
        if len(group) < MIN_SAMPLES:
            continue
        worst = min(group, key=lambda k: track.margin[k])
        polygon = np.array([run.frame_positions[c].v[worst, :2]
                            for foot in track.feet[worst] for c in corners[foot]])
        distance, direction = signed_margin(track.com[worst, :2], polygon)
        after = group[-1] + 1
        while after < len(track.t) and np.isfinite(track.margin[after]) \
                and track.margin[after] < 0.0:
            after += 1
        end = track.t[min(after, len(track.t) - 1)]
        out.append(Overhang(float(track.t[group[0]]), float(track.t[worst]), float(end),
                            float(-distance), (float(direction[0]), float(direction[1])),
                            track.feet[worst]))
    return out


def balance_section(run: RunData, phases: list[dict]) -> tuple[dict, list[Overhang]]:
    """The summary's `balance` entry (per phase: samples on the feet alone, the smallest
    margin and when) and the overhangs it found."""
    track = balance_track(run)
    if track is None:
        return {"skipped": "the log lacks the URDF, the feet's sole corners on /tf, the truth "
                           "base or the joints"}, []
    found = overhangs(track, run)
    per_phase = []
    for phase in phases:
        start, end = phase["start_s"], phase["end_s"]
        mask = (track.t >= start) & (track.t < (end if end is not None else np.inf)) \
            & np.isfinite(track.margin)
        entry: dict = {"phase": phase["phase"], "samples_on_feet": int(mask.sum()),
                       "min_margin_m": None, "min_margin_time_s": None}
        if mask.any():
            k = int(np.flatnonzero(mask)[np.argmin(track.margin[mask])])
            entry["min_margin_m"] = float(track.margin[k])
            entry["min_margin_time_s"] = float(track.t[k])
        per_phase.append(entry)
    section = {"samples": len(track.t),
               "samples_on_feet": int(np.isfinite(track.margin).sum()),
               "per_phase": per_phase,
               "overhangs": [{"start_s": o.start_s, "worst_s": o.worst_s, "end_s": o.end_s,
                              "distance_m": o.distance, "direction": list(o.direction),
                              "feet": list(o.feet)} for o in found]}
    return section, found
