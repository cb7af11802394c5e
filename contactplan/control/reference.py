"""Desired motion between planned poses: what the online QP tracks at each instant.

A plan gives one static pose per phase. Between two phases the whole body blends from one
pose to the next (min-jerk) while the task's transition motions shape the paths of single
points: a swing lifts a foot over an arc and puts it down softly, a foot rotation pivots a
loaded foot on its toe, a release takes a contact away along its normal. The support set
(which contacts carry the robot) follows the same timeline; it decides the static torques.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from contactplan.control.anchoring import feet_only, foot_anchor_shift, normal_force_shares
from contactplan.control.motions import blend, pivot, slerp, swing_path
from contactplan.control.qp import PointTarget, Reference
from contactplan.model.robot import RobotModel, rotation_from_quat
from contactplan.spec.task import (
    MoveMotion,
    ReleaseMotion,
    RotateFootMotion,
    SwingMotion,
    TaskSpec,
    TransitionSpec,
)

TOUCHDOWN_TIME = 0.8  # s of guarded descent (and compliant-ankle settling) after a swing
SEARCH_DEPTH = 0.03  # m a landing foot may descend below its planned location to find contact
ADMITTANCE = 4e-5  # m/s per N of foot force error
ADMITTANCE_RANGE = 0.03  # m a supporting foot may be moved along its normal by admittance
HANDOVER_SHARE = 1.0  # last part of a shift in which a released contact gives up its load
DROP_SHARE = 0.3  # part of the final move over which a dropped contact gives up its load
APPROACH_DISTANCE = 0.05  # m off the surface from which a new contact comes in
TOUCH_FORCE_SHARE = 0.05  # share of the robot's weight that makes a foot count as landed
LIFT_OFF_HEIGHT = 0.01  # m a swinging sole must rise before a touch can end its swing early
VIA = "via:"  # keyframe label of a via pose: "via:<from>><to>@<share of the move>"


@dataclass
class PlannedContact:
    """A contact of a planned pose, as the controller needs it."""

    name: str
    kind: str
    frame: str  # point frame, or sole frame (planar)
    normal: np.ndarray
    points: list[dict[str, Any]]  # plan.json contact records (force points)


def looser_floor(a: PlannedContact, b: PlannedContact) -> PlannedContact:
    """Contact `b` (the next pose's record of a contact both poses hold) with, at each force
    point, the lower of the two poses' lower force bounds: what the contact may carry on the
    way from one pose to the other, before the body is where the next pose's floor holds."""
    floor = {point["frame"]: point["force_min"] for point in a.points}
    points = [dict(point, force_min=min(point["force_min"],
                                        floor.get(point["frame"], point["force_min"])))
              for point in b.points]
    return dataclasses.replace(b, points=points)


@dataclass
class PlannedPose:
    """One phase of the chosen sequence, with forward kinematics precomputed."""

    name: str
    q: np.ndarray
    torques: np.ndarray
    contacts: dict[str, PlannedContact]
    com: np.ndarray
    torso_rotation: np.ndarray
    frames: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


@dataclass
class Window:
    motion: Any
    start: float
    end: float


@dataclass
class Segment:
    """A hold of phase k, or the transition from phase k to k+1."""

    kind: str  # "hold" or "transition"
    phase: int
    duration: float
    windows: list[Window] = field(default_factory=list)
    keyframes: list[tuple[float, str]] = field(default_factory=list)  # (time, "a"|"support"|"b")
    transition: TransitionSpec | None = None
    moving: list[str] = field(default_factory=list)  # contacts lifted by swings or releases

    @property
    def body(self) -> tuple[float, float]:
        """The last body move (towards the next phase's pose), via poses included."""
        keys = [k for k in self.keyframes if not k[1].startswith(VIA)]
        return keys[-2][0], keys[-1][0]

    @property
    def before_body(self) -> str:
        """The keyframe the last body move starts from."""
        return [k for k in self.keyframes if not k[1].startswith(VIA)][-2][1]

    @property
    def shift_end(self) -> float:
        """When the body is on the support pose (0 without one)."""
        return next((t for t, label in self.keyframes if label == "support"), 0.0)


def _planned_pose(record: dict[str, Any], name: str, kinds: dict[str, str], robot: RobotModel,
                  frames: set[str]) -> PlannedPose:
    torso = robot.spec.torso_link if robot.spec else "torso"
    q = np.asarray(record["q"])
    robot.update(q)
    contacts: dict[str, PlannedContact] = {}
    for point in record["contacts"]:
        contact_name = point["contact"]
        kind = kinds[contact_name]
        contact = contacts.setdefault(contact_name, PlannedContact(
            contact_name, kind, _frame(robot, contact_name, kind), np.asarray(point["normal"]),
            []))
        contact.points.append(point)
    return PlannedPose(
        name=name, q=q,
        torques=np.array([record["torques"][n] for n in robot.joint_names]),
        contacts=contacts, com=robot.com(), torso_rotation=robot.rotation(torso),
        frames={f: (robot.position(f), robot.rotation(f)) for f in frames},
    )


def planned_poses(plan: dict[str, Any], robot: RobotModel, task: TaskSpec
                  ) -> tuple[list[PlannedPose], list[PlannedPose | None]]:
    """The chosen sequence of a plan document and its transitions' support poses, with
    forward kinematics of every contact frame precomputed."""
    by_id = {c["id"]: c for phase in plan["phases"] for c in phase["candidates"]}
    if robot.joint_names != plan["joint_names"]:
        raise ValueError("the plan was made for another joint order (another robot model?)")
    frames = {_frame(robot, c.point, c.kind) for phase in task.phases for c in phase.contacts}
    poses = []
    for phase, node in zip(task.phases, plan["sequence"], strict=True):
        kinds = {c.point: c.kind for c in phase.contacts}
        poses.append(_planned_pose(by_id[node], phase.name, kinds, robot, frames))
    supports: list[PlannedPose | None] = []
    transitions = plan.get("transitions", [])
    for k, phase in enumerate(task.phases[:-1]):
        record = transitions[k]["support_pose"] if k < len(transitions) else None
        if record is None or not record["feasible"]:
            supports.append(None)
            continue
        kinds = {c.point: c.kind for c in phase.contacts}
        supports.append(_planned_pose(record, phase.name + "/support", kinds, robot, frames))
    return poses, supports


def planned_vias(plan: dict[str, Any], robot: RobotModel, task: TaskSpec
                 ) -> list[dict[str, PlannedPose]]:
    """Per transition, its feasible via poses by keyframe label (see plan/via.py)."""
    frames = {_frame(robot, c.point, c.kind) for phase in task.phases for c in phase.contacts}
    out: list[dict[str, PlannedPose]] = []
    transitions = plan.get("transitions", [])
    for k, phase in enumerate(task.phases[:-1]):
        vias: dict[str, PlannedPose] = {}
        entries = transitions[k].get("via_poses", []) if k < len(transitions) else []
        kinds = {c.point: c.kind for p in (phase, task.phases[k + 1]) for c in p.contacts}
        for entry in entries:
            for via in entry.get("poses", []):
                record = via["pose"]
                if not record["feasible"]:
                    continue
                label = f"{VIA}{entry['move']}@{via['at']:g}"
                vias[label] = _planned_pose(record, f"{phase.name}/{label}", kinds, robot,
                                            frames)
        out.append(vias)
    return out


def _frame(robot: RobotModel, point: str, kind: str) -> str:
    if kind == "planar" and robot.spec is not None:
        return robot.spec.feet[point].sole
    return robot.frame_of(point)


def segments(task: TaskSpec, has_support: list[bool],
             vias: list[dict[str, Any]] | None = None) -> list[Segment]:
    """The timeline skeleton: hold, transition, hold, ..., hold.

    A transition that lifts contacts first moves the body onto its planned support pose
    (`shift`), holds it while the motions run, then moves to the next phase's pose. A body
    move with a via pose (labels in `vias[k]`) passes through it half way.
    """
    transitions = {t.from_: t for t in task.transitions}
    out: list[Segment] = []
    for k, phase in enumerate(task.phases):
        out.append(Segment("hold", k, phase.hold))
        if k + 1 == len(task.phases):
            break
        transition = transitions.get(phase.name) or TransitionSpec.model_validate(
            {"from": phase.name, "to": task.phases[k + 1].name})
        support = has_support[k]
        t = transition.shift if support else 0.0
        keyframes: list[tuple[float, str]] = [(0.0, "a")] + ([(t, "support")] if support else [])
        windows = []
        moving = []
        for motion in transition.motions:
            windows.append(Window(motion, t, t + motion.duration))
            t += motion.duration
            if isinstance(motion, MoveMotion):
                keyframes.append((t, "b"))
                continue
            if isinstance(motion, SwingMotion):
                moving.append(motion.swing)
                t += TOUCHDOWN_TIME
            if isinstance(motion, ReleaseMotion):
                moving.append(motion.release)
            if support:
                keyframes.append((t, "support"))
        if keyframes[-1][1] != "b":
            if support:
                t += transition.final_move
                keyframes.append((t, "b"))
            else:
                keyframes = [(0.0, "a"), (t, "b")]
        labels = vias[k] if vias is not None and k < len(vias) else {}
        keyframes = _with_vias(keyframes, labels)
        out.append(Segment("transition", k, t, windows, keyframes, transition, moving))
    return out


def _with_vias(keyframes: list[tuple[float, str]], labels: Any) -> list[tuple[float, str]]:
    """Insert each "via:x>y@s" a share s of the way between consecutive keyframes x -> y."""
    out = [keyframes[0]]
    for (t0, la), (t1, lb) in zip(keyframes, keyframes[1:], strict=False):
        prefix = f"{VIA}{la}>{lb}@"
        if la != lb:
            shares = sorted((float(label[len(prefix):]), label) for label in labels
                            if label.startswith(prefix))
            out.extend((t0 + share * (t1 - t0), label) for share, label in shares)
        out.append((t1, lb))
    return out


class ReferenceGenerator:
    """Desired pose, point targets and support set at (segment, time in segment)."""

    def __init__(self, robot: RobotModel, poses: list[PlannedPose],
                 supports: list[PlannedPose | None], task: TaskSpec,
                 vias: list[dict[str, PlannedPose]] | None = None) -> None:
        self.robot = robot
        self.poses = poses
        self.supports = supports
        self.vias = vias or [{} for _ in poses]
        self.task = task
        self.feet = set(robot.spec.feet) if robot.spec else set()
        # where contacts really are, relative to the plan: found by guarded touchdowns
        self.offsets: dict[str, np.ndarray] = {}
        self.foot_forces: dict[str, float] = {}  # measured upward force per foot, set per tick
        self.touch_force = TOUCH_FORCE_SHARE * robot.mass * 9.81
        self._landed: dict[tuple[int, str], np.ndarray] = {}
        self._landed_at: dict[tuple[int, str], float] = {}
        self.planted: set[str] = set()  # unloaded contacts still held in place this tick
        self.unload: dict[str, float] = {}  # contact -> share of its force bounds this tick
        self._keep: dict[tuple[int, str], tuple[np.ndarray, ...]] = {}
        self.rotation_offsets: dict[str, np.ndarray] = {}
        self._carried: set[tuple[int, str]] = set()
        # the estimated world positions of the soles (set by the executor); with it, a phase
        # carried by the feet alone places the body relative to where they are (anchoring.py)
        self.measure_soles: Callable[[], dict[str, np.ndarray]] | None = None
        self.anchors: dict[int, np.ndarray] = {}  # phase -> body shift [m, world]
        self._anchor_start: dict[int, np.ndarray] = {}  # ... at the start of the move into it
        self.pelvis_estimate: np.ndarray | None = None  # set per tick by the executor
        # () -> (turn, move): p_model = turn @ p_world + move, from the estimated base to the
        # QP model's own (set by the executor; None: the two frames coincide)
        self.model_drift: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None
        self._landed_rotation: dict[tuple[int, str], np.ndarray] = {}
        self.resync_requested: int | None = None
        self._swing_drift: dict[tuple[int, str], tuple[np.ndarray, np.ndarray]] = {}
        self._lifted: set[tuple[int, str]] = set()  # swings whose foot has left its surface
        self._lift_start: dict[tuple[int, str], float] = {}  # sole height at lift-off
        # the planned pelvis orientation, given to the QP only when it tracks it
        controller = task.controller
        self._pelvis_targets = (controller.pelvis_orientation_target == "plan"
                                and controller.tasks.pelvis_orientation.weight > 0)
        self._base_rotations: dict[int, np.ndarray] = {}  # id(pose) -> its pelvis rotation

    def _base_rotation(self, pose: PlannedPose) -> np.ndarray:
        found = self._base_rotations.get(id(pose))
        if found is None:
            found = self._base_rotations[id(pose)] = rotation_from_quat(pose.q[3:7])
        return found

    def _keyframe_pose(self, segment: Segment, label: str) -> PlannedPose:
        if label == "a":
            return self.poses[segment.phase]
        if label == "b":
            return self.poses[segment.phase + 1]
        if label.startswith(VIA):
            return self.vias[segment.phase][label]
        support = self.supports[segment.phase]
        assert support is not None
        return support

    def _interval(self, segment: Segment, t: float) -> tuple[PlannedPose, PlannedPose, float,
                                                               float]:
        """The keyframe poses around t, the time into that interval and its length."""
        keys = segment.keyframes
        for (t0, la), (t1, lb) in zip(keys, keys[1:], strict=False):
            if t < t1 or (t1, lb) == keys[-1]:
                return (self._keyframe_pose(segment, la), self._keyframe_pose(segment, lb),
                        min(max(t - t0, 0.0), t1 - t0), t1 - t0)
        raise AssertionError("keyframes cover the segment")

    def _body(self, segment: Segment, t: float) -> tuple[
            np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray,
            np.ndarray | None, np.ndarray]:
        """The blended joints, pelvis, CoM (each with its rate), torso rotation, pelvis rotation
        (None unless the QP tracks it) and static torques at time t of the segment."""
        a, b, local, duration = self._interval(segment, t)
        joints, joint_rate = blend(a.q[7:], b.q[7:], local, duration)
        pelvis, pelvis_rate = blend(a.q[:3], b.q[:3], local, duration)
        com, com_rate = blend(a.com, b.com, local, duration)
        torso = slerp(a.torso_rotation, b.torso_rotation, local, duration)
        base = (slerp(self._base_rotation(a), self._base_rotation(b), local, duration)
                if self._pelvis_targets else None)
        torques, _ = blend(a.torques, b.torques, local, duration)
        return joints, joint_rate, pelvis, pelvis_rate, com, com_rate, torso, base, torques

    def hold(self, k: int) -> tuple[Reference, list[str], set[str]]:
        pose = self.poses[k]
        points = {c.frame: self._target(pose, c.frame, c.kind) for c in pose.contacts.values()}
        z = np.zeros(len(pose.q) - 7, pose.q.dtype)  # np.zeros_like(pose.q[7:]), cheaper
        self._shift(points)
        self.planted = set()
        self.unload = {}
        shift = self.anchors.get(k)
        if shift is None:
            pelvis, com = pose.q[:3].copy(), pose.com.copy()
        else:  # the body where the feet really are (measured as the phase was entered)
            pelvis, com = pose.q[:3] + shift, pose.com + shift
        ref = Reference(pose.q[7:].copy(), z, pelvis, np.zeros(3), com, np.zeros(3),
                        pose.torso_rotation, points, pose.torques.copy(),
                        self._base_rotation(pose) if self._pelvis_targets else None)
        return ref, list(pose.contacts), set()

    def _target(self, pose: PlannedPose, frame: str, kind: str) -> PointTarget:
        position, rotation = pose.frames[frame]
        if kind == "planar":
            return PointTarget(position.copy(), rotation=rotation.copy(), gains="foot_position")
        return PointTarget(position.copy(), gains="hand_position")

    def transition(self, segment: Segment, t: float) -> tuple[Reference, list[str], set[str]]:
        """Reference, support contacts (names) and compliant feet at time t of a transition."""
        a, b = self.poses[segment.phase], self.poses[segment.phase + 1]
        self.planted = set()
        self.unload = {}
        joints, joint_rate, pelvis, pelvis_rate, com, com_rate, torso, base, torques = self._body(
            segment, t)
        shift, shift_rate = self._anchor(segment, t)
        pelvis, pelvis_rate = pelvis + shift, pelvis_rate + shift_rate
        com, com_rate = com + shift, com_rate + shift_rate
        names = list(dict.fromkeys(list(a.contacts) + list(b.contacts)))
        motion_of: dict[str, Window] = {}
        for w in segment.windows:
            name = getattr(w.motion, "swing", None) or getattr(w.motion, "release", None) or \
                getattr(w.motion, "rotate_foot", None)
            if name is not None:
                motion_of[name] = w
        points: dict[str, PointTarget] = {}
        support: list[str] = []
        compliant: set[str] = set()
        body_started = t >= segment.body[0]
        body_done = t >= segment.body[1]
        for name in names:
            contact = a.contacts.get(name) or b.contacts[name]
            frame, kind = contact.frame, contact.kind
            window = motion_of.get(name)
            pa, ra = a.frames[frame]
            pb, rb = b.frames[frame]
            if window is not None and isinstance(window.motion, SwingMotion):
                target, landed, soft = self._swing(segment, window, a, b, contact, t)
                points[frame] = target
                if landed:
                    support.append(name)
                if soft:
                    compliant.add(name)
            elif window is not None and isinstance(window.motion, ReleaseMotion):
                shift = segment.shift_end if self.supports[segment.phase] is not None else 0.0
                if t < shift:
                    # the body moves onto its support pose while this contact stays planted
                    # (a hard task, as a foot before its swing): it hands over its load during
                    # the shift and lifts only after it. Left free, the QP's model would rise
                    # or slide on the other contacts while the real body, still resting on
                    # this one, cannot follow (a hip leaving a seat)
                    points[frame] = self._target(a, frame, kind)
                    support.append(name)
                    self.unload[name] = min(1.0, (1.0 - t / shift) / HANDOVER_SHARE)
                elif t < window.start and shift == 0.0:
                    points[frame] = self._target(a, frame, kind)
                    support.append(name)
                elif window.start <= t < window.end and shift == 0.0:
                    offset, rate = blend(np.zeros(3), window.motion.retreat * contact.normal,
                                         t - window.start, window.end - window.start)
                    points[frame] = PointTarget(pa + offset, rate, gains="hand_position")
            elif window is not None and isinstance(window.motion, RotateFootMotion):
                points[frame] = self._rotate(window, a, b, contact, t)
                support.append(name)
            elif name in a.contacts and name in b.contacts and kind == "point":
                # a kept point contact (a wrist on a bar, the chest) slides to where the plan
                # puts it next, with the body
                ka, kb, local, duration = self._interval(segment, t)
                position, rate = blend(ka.frames[frame][0], kb.frames[frame][0], local, duration)
                points[frame] = PointTarget(position, rate, None, "hand_position")
                support.append(name)
            elif name in a.contacts and name in b.contacts:
                # a kept foot stays where it is: the plan may place it a little elsewhere in
                # the next phase, but sliding a loaded foot is not a motion we command
                key = (segment.phase, frame)
                carried = key in self._carried  # the offsets already hold this location
                points[frame] = PointTarget((pb if carried else pa).copy(), np.zeros(3),
                                            (rb if carried else ra).copy()
                                            if kind == "planar" else None,
                                            "foot_position" if kind == "planar" else
                                            "hand_position")
                if not carried:
                    self._keep[key] = (pa, pb, ra, rb)
                support.append(name)
            elif name in a.contacts:  # dropped without a release motion: follows the body
                # it hands its load to the other contacts over the first part of the final
                # move (the legs take the weight off the hip before the body rises)
                if not body_started:
                    points[frame] = self._target(a, frame, kind)
                    support.append(name)
                else:
                    progress = (t - segment.body[0]) / max(segment.body[1] - segment.body[0],
                                                          1e-9)
                    if progress < DROP_SHARE:
                        support.append(name)
                        self.unload[name] = 1.0 - progress / DROP_SHARE
            else:  # a new contact: approach it from off its surface, with the final move
                if not body_started:
                    continue  # nothing to track yet: the body goes where the plan says
                local = min(max(t - segment.body[0], 0.0), segment.body[1] - segment.body[0])
                duration = segment.body[1] - segment.body[0]
                normal = b.contacts[name].normal
                # from where the body has brought it (the pose before the final move)
                start = self._keyframe_pose(segment, segment.before_body).frames[frame][0]
                position, rate = swing_path(start, pb, normal, normal, APPROACH_DISTANCE, 0.0,
                                            local, duration)
                rotation = slerp(ra, rb, local, duration) if kind == "planar" else None
                points[frame] = PointTarget(position, rate, rotation,
                                            "foot_position" if kind == "planar" else
                                            "hand_position")
                if body_done:
                    support.append(name)
        for (phase, frame), (pa_, pb_, ra_, rb_) in list(self._keep.items()):
            if phase == segment.phase and t >= segment.duration - 1e-9:
                # carry the kept location into the next phase's targets (once)
                self.offsets[frame] = self.offsets.get(frame, np.zeros(3)) + (pa_ - pb_)
                turn = self.rotation_offsets.get(frame, np.eye(3))
                self.rotation_offsets[frame] = turn @ ra_ @ rb_.T
                del self._keep[(phase, frame)]
                self._carried.add((phase, frame))
        swinging = {w.motion.swing for w in segment.windows if isinstance(w.motion, SwingMotion)}
        self._shift(points, skip={a.contacts.get(n, b.contacts.get(n)).frame for n in swinging
                                  if n in a.contacts or n in b.contacts})
        ref = Reference(joints, joint_rate, pelvis, pelvis_rate, com, com_rate, torso, points,
                        torques, base)
        return ref, support, compliant

    def _anchor(self, segment: Segment, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The body's shift from the plan's place and its rate, blended over the transition's
        body motion.

        Measured once, as the transition starts (from the feet that then carry at least the
        touch force): a next phase held by the feet alone gets the feet's force-weighted
        displacement from the plan, any other phase none. Into a feet-only phase the blend
        starts where the body is (the estimated pelvis's offset from the plan): contacts that
        held the body off its reference (a chest's friction on a bar) let go during it, and a
        body pulled towards a reference it could not reach would lurch when they do.
        """
        k = segment.phase + 1
        if k not in self.anchors:
            pose = self.poses[k]
            shift = np.zeros(3)
            start = self.anchors.get(segment.phase, np.zeros(3))
            if self.measure_soles is not None and feet_only(pose.contacts, self.feet):
                measured = {foot: position for foot, position in self.measure_soles().items()
                            if self.foot_forces.get(foot, 0.0) >= self.touch_force}
                planned = {name: pose.frames[c.frame][0] for name, c in pose.contacts.items()}
                shift = foot_anchor_shift(normal_force_shares(pose.contacts), planned, measured)
                if self.pelvis_estimate is not None:
                    start = self.pelvis_estimate - self.poses[segment.phase].q[:3]
                self.resync_requested = segment.phase
            self.anchors[k] = shift
            self._anchor_start[k] = start
        return blend(self._anchor_start[k], self.anchors[k], t, segment.body[1])

    def move_targets(self, phase: int, turn: np.ndarray, move: np.ndarray) -> None:
        """Carry the held contacts' targets along a rigid change of the model's frame
        (p -> turn @ p + move), as the model's base is moved onto the estimate."""
        pose = self.poses[phase]
        frames = set(self.offsets) | {c.frame for c in pose.contacts.values()}
        for frame in frames & set(pose.frames):
            planned = pose.frames[frame][0]
            offset = self.offsets.get(frame, np.zeros(3))
            self.offsets[frame] = turn @ (planned + offset) + move - planned
            self.rotation_offsets[frame] = turn @ self.rotation_offsets.get(frame, np.eye(3))

    def comply(self, foot_frames: dict[str, tuple[str, np.ndarray]], desired: dict[str, float],
               dt: float) -> None:
        """Foot force admittance: press supporting feet along their normal until they carry
        at least `desired` (the minimum press of the static torques).

        A position-controlled foot that the model puts on its surface may in reality hover a
        few millimetres above it (joint servo errors, estimation errors) and then carries no
        load; pressing it down by the force error, slowly, restores the contact.
        `foot_frames`: foot -> (sole frame, surface normal) of the feet in support.
        """
        for foot, (frame, normal) in foot_frames.items():
            # only restore a contact that is being lost (press down, never lift): raising a
            # foot because it carries less than its share would undo a weight shift
            error = max(desired.get(foot, 0.0) - self.foot_forces.get(foot, 0.0), 0.0)
            offset = self.offsets.get(frame)
            if offset is None:
                offset = np.zeros(3)
            step = -ADMITTANCE * error * dt * normal
            along = float(normal @ (offset + step))
            if -ADMITTANCE_RANGE <= along <= ADMITTANCE_RANGE:
                self.offsets[frame] = offset + step

    def _shift(self, points: dict[str, PointTarget], skip: set[str] = frozenset()) -> None:
        """Move targets by the offsets found at touchdown (the contact is where it landed)."""
        for frame, offset in self.offsets.items():
            if frame in points and frame not in skip:
                points[frame].position = points[frame].position + offset
                turn = self.rotation_offsets.get(frame)
                if turn is not None and points[frame].rotation is not None:
                    points[frame].rotation = turn @ points[frame].rotation

    def _swing(self, segment: Segment, window: Window, a: PlannedPose, b: PlannedPose,
               contact: PlannedContact, t: float) -> tuple[PointTarget, bool, bool]:
        motion: SwingMotion = window.motion
        frame = contact.frame
        pa, ra = a.frames[frame]
        pb, rb = b.frames[frame]
        planar = contact.kind == "planar"
        gains = "foot_position" if planar else "hand_position"
        normal_a = a.contacts[contact.name].normal if contact.name in a.contacts else \
            np.array([0.0, 0.0, 1.0])
        normal_b = b.contacts[contact.name].normal if contact.name in b.contacts else normal_a
        pa = pa + self.offsets.get(frame, np.zeros(3)) if (segment.phase, frame) not in \
            self._landed else pa
        if t < window.start:
            # with a support pose the body moves onto the other contacts first: this one stays
            # planted (a hard task) and in support, its load ramped down to zero by the swing
            loaded = contact.name in a.contacts
            if contact.name in a.contacts:
                self.planted.add(frame)
                if self.supports[segment.phase] is not None and window.start > 0:
                    self.unload[contact.name] = max(1.0 - t / window.start, 0.0)
            return PointTarget(pa.copy(), rotation=ra if planar else None, gains=gains), \
                loaded, False
        duration = window.end - window.start
        local = t - window.start
        key = (segment.phase, frame)
        planned = pb
        if key not in self._landed and self.model_drift is not None:
            # a swing aims at a place in the world; the QP tracks it in its model, whose base
            # (integrated, closed on the estimate only through the body tasks) drifts from the
            # estimated one by centimetres: aim where the world place is in the model at
            # lift-off
            if key not in self._swing_drift:
                self._swing_drift[key] = self.model_drift()
            turn, move = self._swing_drift[key]
            pb, rb = turn @ pb + move, turn @ rb
        if local >= duration and contact.name in self.feet:
            pb = self._touchdown(segment, frame, contact.name, pb, normal_b,
                                 (local - duration) / TOUCHDOWN_TIME, planned, rb)
        if local < duration and key not in self._landed:
            position, rate = swing_path(pa, pb, normal_a, normal_b, motion.lift, motion.clearance,
                                        local, duration)
            force = self.foot_forces.get(contact.name, 0.0)
            if self._left_surface(key, contact.name, normal_a, force):
                self._lifted.add(key)
            if (contact.name in self.feet and local > 0.5 * duration and key in self._lifted
                    and force >= self.touch_force):
                # touched down early (e.g. heel first): the contact is here, stop the swing;
                # only after a lift-off (a foot still dragged along its surface would
                # otherwise 'land' at the swing's height above it)
                self._land(key, frame, position, planned, rb, b.frames[frame][1])
                self._landed_at[key] = local
                pb = position
            rotation = None
            if planar:
                rotation = slerp(ra, rb, local, duration)
                if motion.touchdown == "soft":
                    # toe up through the second half of the swing, about the foot's y axis
                    s = min(max((local / duration - 0.5) * 2, 0.0), 1.0)
                    lateral = rotation[:, 1]
                    rotation = pin.exp3(-motion.toe_up * s * lateral) @ rotation
            return PointTarget(position, rate, rotation, gains, motion.orientation_weight), \
                False, False
        if key in self._landed:
            # where it landed, plus what the foot-force admittance has added since
            pb = b.frames[frame][0] + self.offsets.get(frame, np.zeros(3))
            rb = self._landed_rotation.get(key, rb)
        landed = key in self._landed or contact.name not in self.feet
        if planar and motion.touchdown == "soft":
            # land heel first, then let the compliant ankle lay the sole flat
            settle = min(max(local - self._landed_at.get(key, duration), 0.0) / TOUCHDOWN_TIME,
                         1.0)
            lateral = rb[:, 1]
            rotation = pin.exp3(-motion.toe_up * (1.0 - settle) * lateral) @ rb
            return PointTarget(pb.copy(), rotation=rotation, gains=gains), landed, settle < 1.0
        return PointTarget(pb.copy(), rotation=rb if planar else None, gains=gains), landed, False

    def _left_surface(self, key: tuple[int, str], foot: str, normal: np.ndarray,
                      force: float) -> bool:
        """Whether a swinging foot has really left its surface: its estimated sole risen
        LIFT_OFF_HEIGHT along the surface normal from where the swing started (a loaded
        foot's force hovers around the touch force while it is dragged), or, without sole
        estimates, its force below the touch force."""
        soles = self.measure_soles() if self.measure_soles is not None else {}
        if foot not in soles:
            return force < self.touch_force
        height = float(normal @ soles[foot])
        start = self._lift_start.setdefault(key, height)
        return height - start > LIFT_OFF_HEIGHT

    def _touchdown(self, segment: Segment, frame: str, foot: str, aim: np.ndarray,
                   normal: np.ndarray, progress: float, planned: np.ndarray,
                   rotation: np.ndarray) -> np.ndarray:
        """Guarded descent: lower the foot along the normal until its sensor feels the ground.

        `aim`: the landing place in the model's frame; `planned`: the plan's (the offsets
        are kept relative to it); `rotation`: the landing orientation in the model's frame.
        """
        key = (segment.phase, frame)
        if key in self._landed:
            return self._landed[key]
        target = aim - min(max(progress, 0.0), 1.0) * SEARCH_DEPTH * normal
        if self.foot_forces.get(foot, 0.0) >= self.touch_force or progress >= 1.0:
            self._land(key, frame, target, planned, rotation,
                       self.poses[segment.phase + 1].frames[frame][1])
        return target

    def _land(self, key: tuple[int, str], frame: str, position: np.ndarray,
              planned: np.ndarray, rotation: np.ndarray, planned_rotation: np.ndarray) -> None:
        """Record a landing: the model-frame place and orientation the foot is held at from
        now on, as offsets from the plan's (later phases' targets move with them)."""
        self._landed[key] = position
        self.offsets[frame] = position - planned
        self._landed_rotation[key] = rotation
        self.rotation_offsets[frame] = rotation @ planned_rotation.T

    def _rotate(self, window: Window, a: PlannedPose, b: PlannedPose, contact: PlannedContact,
                t: float) -> PointTarget:
        """Toe down (heel up), turn about the toe to the next yaw, toe up (heel down)."""
        motion: RotateFootMotion = window.motion
        frame = contact.frame
        pa, ra = a.frames[frame]
        _, rb = b.frames[frame]
        robot = self.robot
        toe = robot.spec.feet[contact.name].toe if robot.spec else frame
        toe_a = a.frames.get(toe, (None,))[0]
        if toe_a is None:
            robot.update(a.q)
            toe_a = robot.position(toe)
            a.frames[toe] = (toe_a, robot.rotation(toe))
        third = (window.end - window.start) / 3
        local = min(max(t - window.start, 0.0), 3 * third)
        lateral = ra[:, 1]
        heel_angle = np.arcsin(min(motion.heel_lift / 0.26, 0.9))  # ~sole length
        if local < third:  # toe down: heel up about the foot's lateral axis
            angle, _ = blend(np.zeros(1), np.array([heel_angle]), local, third)
            rotation = pin.exp3(angle[0] * lateral) @ ra
        elif local < 2 * third:  # turn on the toe
            turned = slerp(ra, rb, local - third, third)
            rotation = pin.exp3(heel_angle * turned[:, 1]) @ turned
        else:  # toe up: heel down
            angle, _ = blend(np.array([heel_angle]), np.zeros(1), local - 2 * third, third)
            rotation = pin.exp3(angle[0] * rb[:, 1]) @ rb
        position = pivot(pa, ra, toe_a, rotation)
        return PointTarget(position, rotation=rotation, gains="foot_position")
