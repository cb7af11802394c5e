"""Contacts the plan did not ask for, found in a run log.

The plan balances the body on its phases' contacts only. Anything else the emulated body
presses on either carries load that no pose of the plan counted on (a head resting on a roll
cage post, a thigh levered on a seat edge, a heel against the seat base) or is a collision
with a body the environment file marks as an obstacle. A run can succeed with them, and
its success then rests on them: a user wants to see each one, where, when and how hard.

A touch (`/contacts/truth`: a robot link on an environment body) is *planned* when its body
is the surface body of a contact of the phase being executed or of the next one (a phase's
time holds its pose and then runs the transition to the next) and its link is the link of
that contact's point or one joint away from it (a forearm point is also touched by the next
forearm segment); touches of obstacles are never planned. Unplanned touches of one
(link, body) pair less than `MERGE_GAP_S` apart form one interval; intervals whose peak
force stays below `FORCE_SHARE` of the robot's weight are left out (grazing).

Everything comes from the log: the task, robot and environment files and the URDF the run
attached. Without the task file only the obstacles' touches are found; without the
environment file, none.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from bisect import bisect_right
from dataclasses import dataclass
from typing import Any

from contactplan.analysis.rundata import (
    RunData,
    attached_environment,
    is_urdf,
    robot_weight,
    yaml_attachments,
)

MERGE_GAP_S = 0.05  # as the replay's contact timeline
FORCE_SHARE = 0.03  # of the robot's weight: a touch whose peak stays below it is grazing
MIN_FORCE = 30.0  # [N] the same when the log does not give the robot's mass


@dataclass(frozen=True)
class UnplannedContact:
    """One interval of a robot link pressing on an environment body that no contact of the
    phase (or the next) puts there; `obstacle` when the body is one."""

    link: str
    body: str
    obstacle: bool
    phase: str  # the phase being executed when it began
    start_s: float
    end_s: float
    peak_force: float  # [N]
    peak_s: float
    mean_force: float  # [N] over the interval's samples


def phase_contacts(files: list[tuple[str, Any]]) -> list[tuple[str, list[tuple[str, str]]]]:
    """Each phase's name and (point, surface) contacts, from the task file among the parsed
    attachments ([] without one). Read leniently, not validated: a log outlives the schema
    its task file was written for."""
    for _, data in files:
        phases = data.get("phases") if isinstance(data, dict) else None
        if not isinstance(phases, list):
            continue
        out = []
        for phase in phases:
            if not isinstance(phase, dict) or "name" not in phase:
                break
            contacts = [(str(c["point"]), str(c["surface"])) for c in phase.get("contacts") or []
                        if isinstance(c, dict) and "point" in c and "surface" in c]
            out.append((str(phase["name"]), contacts))
        else:
            return out
    return []


def _robot(files: list[tuple[str, Any]]) -> dict[str, Any]:
    """The robot file among the parsed attachments (the raw mapping), or {}."""
    for _, data in files:
        if isinstance(data, dict) and isinstance(data.get("feet"), dict) and "points" in data:
            return data
    return {}


class _Links:
    """Which URDF link carries a robot point, and which links are one joint from a link."""

    def __init__(self, urdf: bytes | None, robot: dict[str, Any]) -> None:
        self.parent: dict[str, tuple[str, str]] = {}  # child link -> (parent link, joint type)
        if urdf is not None:
            try:
                root = ET.fromstring(urdf)
            except ET.ParseError:
                root = None
            for joint in root.findall("joint") if root is not None else []:
                child, parent = joint.find("child"), joint.find("parent")
                if child is not None and parent is not None:
                    self.parent[str(child.get("link"))] = (str(parent.get("link")),
                                                           str(joint.get("type")))
        self.robot = robot

    def body_link(self, frame: str) -> str:
        """The moving link a frame is welded to (URDF fixed joints and the robot file's
        added frames followed up)."""
        added = self.robot.get("frames") or {}
        if isinstance(added.get(frame), dict) and "parent" in added[frame]:
            frame = str(added[frame]["parent"])
        seen = set()
        while frame in self.parent and self.parent[frame][1] == "fixed" and frame not in seen:
            seen.add(frame)
            frame = self.parent[frame][0]
        return frame

    def of_point(self, point: str) -> str:
        feet = self.robot.get("feet") or {}
        if isinstance(feet.get(point), dict):
            return str(feet[point].get("link", point))
        points = self.robot.get("points") or {}
        return self.body_link(str(points.get(point, point)))

    def near(self, link: str) -> set[str]:
        """The link and the links one (non-fixed) joint from it."""
        out = {link}
        if link in self.parent:
            out.add(self.body_link(self.parent[link][0]))
        out |= {child for child, (parent, kind) in self.parent.items()
                if kind != "fixed" and self.body_link(parent) == link}
        return out


def planned_pairs(phases: list[tuple[str, list[tuple[str, str]]]], links: _Links
                  ) -> list[set[tuple[str, str]]]:
    """For each phase, the (link, body) pairs its contacts may touch."""
    return [{(link, surface.split(".")[0]) for point, surface in contacts
             for link in links.near(links.of_point(point))} for _, contacts in phases]


def force_threshold(run: RunData) -> float:
    """Peak force [N] from which an unplanned touch is reported."""
    weight = robot_weight(run)
    return MIN_FORCE if weight is None else FORCE_SHARE * weight


def unplanned_contacts(run: RunData) -> list[UnplannedContact]:
    """Every unplanned contact interval of the run (module docstring), by start time."""
    env = attached_environment(run)
    if env is None or not run.contacts:
        return []
    obstacles = {body.name for body in env.bodies if body.obstacle}
    files = yaml_attachments(run)
    phases = phase_contacts(files)
    urdf = run.attachment(is_urdf)
    links = _Links(urdf.data if urdf is not None else None, _robot(files))
    pairs = planned_pairs(phases, links) if phases else None
    names = [name for name, _ in phases]
    enters = [(e.t, e.phase) for e in run.phase_events if e.event == "enter"]
    times = [t for t, _ in enters]
    open_: dict[tuple[str, str], dict[str, Any]] = {}
    done: list[dict[str, Any]] = []
    for t, touches in run.contacts:
        i = bisect_right(times, t) - 1
        phase = enters[i][1] if i >= 0 else (names[0] if names else "")
        allowed: set[tuple[str, str]] = set()
        if pairs is not None and phase in names:
            k = names.index(phase)
            allowed = pairs[k] | (pairs[k + 1] if k + 1 < len(pairs) else set())
        seen: dict[tuple[str, str], float] = {}
        for touch in touches:
            key = (touch.link, touch.body)
            seen[key] = seen.get(key, 0.0) + touch.normal_force
        for key, force in seen.items():
            obstacle = key[1] in obstacles
            if not obstacle and (pairs is None or key in allowed):
                continue
            interval = open_.get(key)
            if interval is not None and t - interval["end"] >= MERGE_GAP_S:
                done.append(open_.pop(key))
                interval = None
            if interval is None:
                interval = open_[key] = {"key": key, "obstacle": obstacle, "phase": phase,
                                         "start": t, "peak": force, "peak_s": t, "sum": 0.0,
                                         "n": 0}
            interval["end"] = t
            interval["sum"] += force
            interval["n"] += 1
            if force > interval["peak"]:
                interval["peak"], interval["peak_s"] = force, t
    done.extend(open_.values())
    least = force_threshold(run)
    return sorted((UnplannedContact(i["key"][0], i["key"][1], i["obstacle"], i["phase"],
                                    i["start"], i["end"], i["peak"], i["peak_s"],
                                    i["sum"] / i["n"])
                   for i in done if i["peak"] >= least),
                  key=lambda c: (c.start_s, c.link, c.body))


def grouped(contacts: list[UnplannedContact]) -> list[dict[str, Any]]:
    """One entry per (link, body) pair: its first interval's start and phase, the time all
    its intervals last together, its peak force and when (the replay's finding lines)."""
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for c in contacts:
        entry = out.setdefault((c.link, c.body), {
            "link": c.link, "body": c.body, "obstacle": c.obstacle, "phase": c.phase,
            "first_s": c.start_s, "duration_s": 0.0, "intervals": 0, "peak_force": 0.0,
            "peak_s": c.peak_s})
        entry["duration_s"] += c.end_s - c.start_s
        entry["intervals"] += 1
        if c.peak_force > entry["peak_force"]:
            entry["peak_force"], entry["peak_s"] = c.peak_force, c.peak_s
    return sorted(out.values(), key=lambda e: (e["first_s"], e["link"], e["body"]))
