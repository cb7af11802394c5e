"""Everything the replay analysis needs from one run.mcap, loaded once into arrays.

A log may be unfinished (the run was killed): `contactplan.log` recovers its complete chunks
and this module loads what they hold, so every later step works on whatever the file has. A
file that is not a contactplan run log raises `NotARunLog` with a one-line reason; a message
that does not have its topic's fields is counted in `RunData.malformed` and skipped, so one bad
record never hides the rest of the run.
"""

from __future__ import annotations

import gc
import json
import xml.etree.ElementTree as ET
from collections import Counter
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from contactplan.log import LOG_FORMAT, LoggedAttachment, LogInfo, LogPass
from contactplan.log.reader import LogFormatError

OPERATOR_TOPIC = "/operator/inputs"
G = 9.81  # [m/s^2]
LIBRARY_PREFIX = "contactplan/"  # what RunLogger writes into the MCAP header's library field


class NotARunLog(ValueError):
    """The file cannot be replayed: missing, not MCAP, another tool's MCAP, or a newer format."""


@dataclass
class Series:
    """Samples of a vector signal: `t` (n,) simulated time [s], `v` (n, k) values (NaN: null)."""

    t: np.ndarray
    v: np.ndarray

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class Joints:
    """A joint topic: arrays (n, joints) in the order of `names` (NaN where not logged)."""

    names: list[str]
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class PhaseEvent:
    t: float
    phase: str
    event: str  # enter, exit, abort
    reason: str


@dataclass(frozen=True)
class Touch:
    """One /contacts/truth entry."""

    link: str
    body: str
    normal_force: float
    position: tuple[float, float, float] | None


@dataclass
class RunData:
    path: Path
    info: LogInfo
    metadata: dict[str, dict[str, str]]
    attachments: list[LoggedAttachment]
    truth_position: Series
    truth_orientation: Series
    estimate_position: Series
    reference_point: Series
    desired_position: Series
    joint_states: Joints | None
    joint_commands: Joints | None
    foot_forces: dict[str, Series]  # sensor name -> upward force (n, 1) [N]
    contacts: list[tuple[float, list[Touch]]]
    phase_events: list[PhaseEvent]
    run_summary: dict[str, Any] | None
    operator_inputs: list[tuple[float, Any]]
    malformed: Counter[str] = field(default_factory=Counter)
    # frame -> (n, 4): the QP model's position minus the target (3), and 1 where the point
    # was a hard support that tick (`/desired/points`); empty for logs without the topic
    point_errors: dict[str, Series] = field(default_factory=dict)
    # frame -> (n, 3): its world position by `/tf` (the emulator's links: ground truth),
    # each message's tree resolved to the world; empty for logs without the topic
    frame_positions: dict[str, Series] = field(default_factory=dict)
    start_s: float | None = None  # log time of the first and last message read
    end_s: float | None = None

    @property
    def has_tf(self) -> bool:
        return self.info.topics.get("/tf", 0) > 0

    def attachment(self, accept: Callable[[LoggedAttachment], bool]) -> LoggedAttachment | None:
        """The last attachment `accept` takes (a later copy of a file supersedes an earlier)."""
        found = [a for a in self.attachments if accept(a)]
        return found[-1] if found else None


def is_urdf(attachment: LoggedAttachment) -> bool:
    return attachment.name.lower().endswith(".urdf") or (
        attachment.media_type in ("application/xml", "text/xml", "application/urdf+xml")
        and b"<robot" in attachment.data[:4096]
    )


# --- per-topic accumulation --------------------------------------------------------------------


def _numeric(
    t: list[float], rows: list[list[Any]], width: int, malformed: Counter[str], topic: str
) -> tuple[np.ndarray, np.ndarray]:
    """(n,) times and (n, width) float rows; null is NaN, a row holding non-numbers is dropped."""
    try:
        return np.asarray(t, dtype=float), np.asarray(rows, dtype=float).reshape(len(t), width)
    except (TypeError, ValueError):
        keep_t, keep = [], []
        for ti, row in zip(t, rows, strict=True):
            try:
                keep.append(np.asarray(row, dtype=float).reshape(width))
                keep_t.append(ti)
            except (TypeError, ValueError):
                malformed[topic] += 1
        return np.asarray(keep_t, dtype=float), np.asarray(keep, dtype=float).reshape(-1, width)


class _Vectors:
    """Collects one fixed-size vector field of a topic."""

    def __init__(self, size: int) -> None:
        self.size = size
        self.t: list[float] = []
        self.v: list[list[Any]] = []

    def add(self, t: float, value: Any) -> None:
        if not isinstance(value, list) or len(value) != self.size:
            raise ValueError("wrong vector size")
        self.t.append(t)
        self.v.append(value)

    def series(self, malformed: Counter[str], topic: str) -> Series:
        t, v = _numeric(self.t, self.v, self.size, malformed, topic)
        return Series(t, v)


class _JointRows:
    """Collects a joint topic as rows [positions, velocities, efforts] in the first message's
    name order; a message in another order is reordered by name (missing joints: NaN)."""

    def __init__(self) -> None:
        self.names: list[str] | None = None
        self.t: list[float] = []
        self.rows: list[list[Any]] = []

    def add(self, t: float, message: dict[str, Any]) -> None:
        names, p = message["name"], message["position"]
        v, e = message["velocity"], message["effort"]
        if not (
            isinstance(names, list)
            and isinstance(p, list)
            and isinstance(v, list)
            and isinstance(e, list)
            and len(names) == len(p) == len(v) == len(e)
        ):
            raise ValueError("joint arrays of different lengths")
        if self.names is None:
            self.names = list(names)
        if names != self.names:  # the hot path is one list comparison
            where = {n: i for i, n in enumerate(names)}
            order = [where.get(n) for n in self.names]
            p, v, e = ([None if i is None else c[i] for i in order] for c in (p, v, e))
        self.t.append(t)
        self.rows.append(p + v + e)

    def joints(self, malformed: Counter[str], topic: str) -> Joints | None:
        if self.names is None:
            return None
        n = len(self.names)
        t, values = _numeric(self.t, self.rows, 3 * n, malformed, topic)
        return Joints(list(self.names), t, values[:, :n], values[:, n : 2 * n], values[:, 2 * n :])


@dataclass
class _Accumulator:
    truth_pose: _Vectors = field(default_factory=lambda: _Vectors(7))  # position, quaternion
    estimate: _Vectors = field(default_factory=lambda: _Vectors(6))  # position, reference point
    desired_position: _Vectors = field(default_factory=lambda: _Vectors(3))
    joint_states: _JointRows = field(default_factory=_JointRows)
    joint_commands: _JointRows = field(default_factory=_JointRows)
    foot_forces: dict[str, _Vectors] = field(default_factory=dict)
    contacts: list[tuple[float, list[Touch]]] = field(default_factory=list)
    phase_events: list[PhaseEvent] = field(default_factory=list)
    run_summary: dict[str, Any] | None = None
    operator_inputs: list[tuple[float, Any]] = field(default_factory=list)
    points: dict[str, _Vectors] = field(default_factory=dict)
    frames: dict[str, _Vectors] = field(default_factory=dict)

    def truth(self, t: float, m: dict[str, Any]) -> None:
        if not (isinstance(m["position"], list) and isinstance(m["orientation"], list)):
            raise ValueError("position, orientation")
        self.truth_pose.add(t, m["position"] + m["orientation"])

    def estimate_msg(self, t: float, m: dict[str, Any]) -> None:
        if not (isinstance(m["position"], list) and isinstance(m["reference_point"], list)):
            raise ValueError("position, reference_point")
        self.estimate.add(t, m["position"] + m["reference_point"])

    def desired(self, t: float, m: dict[str, Any]) -> None:
        self.desired_position.add(t, m["position"])

    def foot_ft(self, t: float, m: dict[str, Any]) -> None:
        for sensor in m["sensors"]:
            force = sensor["upward_force"]
            self.foot_forces.setdefault(str(sensor["name"]), _Vectors(1)).add(t, [force])

    def touches(self, t: float, m: dict[str, Any]) -> None:
        touches = []
        for c in m["contacts"]:
            position = c.get("position")
            where = None
            if isinstance(position, list) and len(position) == 3 and None not in position:
                where = (float(position[0]), float(position[1]), float(position[2]))
            force = c["normal_force"]
            force = np.nan if force is None else float(force)
            touches.append(Touch(str(c["link"]), str(c["body"]), force, where))
        self.contacts.append((t, touches))

    def phase(self, t: float, m: dict[str, Any]) -> None:
        event = str(m["event"])
        if event not in ("enter", "exit", "abort"):
            raise ValueError(f"unknown phase event {event!r}")
        self.phase_events.append(PhaseEvent(t, str(m["phase"]), event, str(m.get("reason", ""))))

    def summary(self, t: float, m: dict[str, Any]) -> None:
        if not isinstance(m.get("success"), bool):
            raise ValueError("success")
        self.run_summary = dict(m)

    def desired_points(self, t: float, m: dict[str, Any]) -> None:
        for point in m["points"]:
            model, target = point["model_position"], point["position"]
            if not (isinstance(model, list) and isinstance(target, list)
                    and len(model) == len(target) == 3):
                raise ValueError("model_position, position")
            error = [float(a) - float(b) for a, b in zip(model, target, strict=True)]
            self.points.setdefault(str(point["name"]), _Vectors(4)).add(
                t, error + [1.0 if point["support"] else 0.0])

    def operator(self, t: float, m: Any) -> None:
        self.operator_inputs.append((t, m))

    def tf(self, t: float, m: dict[str, Any]) -> None:
        for name, position in world_positions(m["transforms"]).items():
            self.frames.setdefault(name, _Vectors(3)).add(t, position)

    def handlers(self) -> dict[str, Callable[[float, Any], None]]:
        return {
            "/truth/base": self.truth,
            "/estimate/base": self.estimate_msg,
            "/desired/base": self.desired,
            "/desired/points": self.desired_points,
            "/joint_states": self.joint_states.add,
            "/joint_commands": self.joint_commands.add,
            "/sensors/foot_ft": self.foot_ft,
            "/contacts/truth": self.touches,
            "/phase": self.phase,
            "/run/summary": self.summary,
            OPERATOR_TOPIC: self.operator,
            "/tf": self.tf,
        }


def world_positions(transforms: list[dict[str, Any]]) -> dict[str, list[float]]:
    """World position of every child frame of one `foxglove.FrameTransforms` message, each
    chain of parents resolved (a frame whose chain does not reach `world` is left out). A
    run's `/tf` gives every link in the world frame: those are read as they are."""
    out: dict[str, list[float]] = {}
    edges: dict[str, dict[str, Any]] = {}
    for tr in transforms:
        child = str(tr["child_frame_id"])
        if tr["parent_frame_id"] == "world":
            a = tr["translation"]
            out[child] = [float(a["x"]), float(a["y"]), float(a["z"])]
        edges[child] = tr
    if len(out) == len(edges):
        return out
    poses: dict[str, tuple[np.ndarray, np.ndarray]] = {"world": (np.zeros(3), np.eye(3))}

    def pose(name: str, depth: int = 0) -> tuple[np.ndarray, np.ndarray] | None:
        if name in poses:
            return poses[name]
        if name not in edges or depth > len(edges):  # unknown parent, or a cycle
            return None
        tr = edges[name]
        above = pose(str(tr["parent_frame_id"]), depth + 1)
        if above is None:
            return None
        a, b = tr["translation"], tr["rotation"]
        translation = np.array([a["x"], a["y"], a["z"]], dtype=float)
        turn = _matrix(np.array([b["x"], b["y"], b["z"], b["w"]], dtype=float))
        poses[name] = (above[0] + above[1] @ translation, above[1] @ turn)
        return poses[name]

    for name in edges:
        if name not in out and (found := pose(name)) is not None:
            out[name] = found[0].tolist()
    return out


def _matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a quaternion (x, y, z, w), normalised."""
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


# --- identification and loading ----------------------------------------------------------------


def _identify(path: Path, info: LogInfo, metadata: dict[str, dict[str, str]]) -> None:
    """Raise NotARunLog unless the file was written by contactplan's RunLogger."""
    fmt = metadata.get("contactplan", {}).get("format")
    if fmt is not None:
        if fmt != LOG_FORMAT:
            raise NotARunLog(f"{path}: log format '{fmt}', this version reads '{LOG_FORMAT}'")
        return
    library = info.header.library if info.header is not None else ""
    if library.startswith(LIBRARY_PREFIX):
        return  # a cut before the format record: the header still says who wrote it
    if info.header is None:
        raise NotARunLog(
            f"{path}: MCAP file ends after {info.file_bytes} bytes, before its header: nothing "
            "to replay"
        )
    topics = sorted(info.topics)
    listed = ", ".join(topics[:4]) + (", ..." if len(topics) > 4 else "") or "none"
    writer = f"'{library}'" if library else "an unknown tool"
    raise NotARunLog(f"{path}: not a contactplan run log (written by {writer}; topics: {listed})")


@contextmanager
def _collector_paused() -> Iterator[None]:
    """Millions of small lists, none cyclic: the cyclic GC would rescan them again and again."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def load_run(path: str | Path) -> RunData:
    """Read a run.mcap (finished or interrupted). Raises NotARunLog if it is not one."""
    path = Path(path)
    if not path.exists():
        raise NotARunLog(f"{path}: no such file")
    if not path.is_file():
        raise NotARunLog(f"{path}: not a file")
    acc = _Accumulator()
    handlers = acc.handlers()
    scan = LogPass(path, topics=set(handlers))  # one scan: messages, metadata, attachments
    malformed: Counter[str] = Counter()
    start = end = None
    unreadable: ValueError | None = None
    try:
        with _collector_paused():
            for topic, t, message in scan.messages():
                start = t if start is None else start
                end = t
                try:
                    handlers[topic](t, message)
                except (KeyError, TypeError, ValueError, AttributeError):
                    malformed[topic] += 1
    except LogFormatError as error:
        raise NotARunLog(f"{path}: not an MCAP file") from error
    except OSError as error:
        raise NotARunLog(f"{path}: cannot read: {error.strerror or error}") from error
    except ValueError as error:  # undecodable message in an otherwise sound record
        unreadable = error
    if unreadable is not None:  # a file that is not a run log says so first
        probe = LogPass(path).run()  # the whole scan, for its metadata and header
        _identify(path, probe.info, probe.metadata)
        raise NotARunLog(f"{path}: unreadable log: {unreadable}") from unreadable
    info, metadata, attachments = scan.info, scan.metadata, scan.attachments
    _identify(path, info, metadata)
    m = malformed
    truth = acc.truth_pose.series(m, "/truth/base")
    estimate = acc.estimate.series(m, "/estimate/base")
    return RunData(
        path=path,
        info=info,
        metadata=metadata,
        attachments=attachments,
        truth_position=Series(truth.t, truth.v[:, :3]),
        truth_orientation=Series(truth.t, truth.v[:, 3:]),
        estimate_position=Series(estimate.t, estimate.v[:, :3]),
        reference_point=Series(estimate.t, estimate.v[:, 3:]),
        desired_position=acc.desired_position.series(m, "/desired/base"),
        joint_states=acc.joint_states.joints(m, "/joint_states"),
        joint_commands=acc.joint_commands.joints(m, "/joint_commands"),
        foot_forces={n: v.series(m, "/sensors/foot_ft") for n, v in acc.foot_forces.items()},
        contacts=acc.contacts,
        phase_events=acc.phase_events,
        run_summary=acc.run_summary,
        operator_inputs=acc.operator_inputs,
        malformed=malformed,
        point_errors={n: v.series(m, "/desired/points") for n, v in acc.points.items()},
        frame_positions={n: v.series(m, "/tf") for n, v in acc.frames.items()},
        start_s=start,
        end_s=end,
    )


# --- robot data carried by the log -------------------------------------------------------------


def yaml_attachments(run: RunData) -> list[tuple[str, Any]]:
    """(name, parsed content) of every attached YAML file that parses."""
    out = []
    for attachment in run.attachments:
        if attachment.name.lower().endswith((".yaml", ".yml")):
            try:
                out.append((attachment.name, yaml.safe_load(attachment.data)))
            except yaml.YAMLError:
                continue
    return out


def environment_spec(files: list[tuple[str, Any]]) -> Any:
    """The environment spec among parsed attachments (`yaml_attachments`), or None."""
    from pydantic import ValidationError

    from contactplan.spec.environment import EnvironmentSpec

    likely_first = sorted(files, key=lambda f: "environment" not in f[0].lower())
    for _, data in likely_first:
        try:
            return EnvironmentSpec.model_validate(data)
        except (ValidationError, TypeError, ValueError):
            continue
    return None


def attached_environment(run: RunData) -> Any:
    """The environment file the run attached, validated, or None."""
    return environment_spec(yaml_attachments(run))


def robot_weight(run: RunData) -> float | None:
    """The robot's weight [N] from the log's metadata (`robot.mass`), or None without it."""
    try:
        return float(run.metadata.get("robot", {})["mass"]) * G
    except (KeyError, TypeError, ValueError):
        return None


def foot_specs(run: RunData) -> dict[str, tuple[str, list[str]]]:
    """Each foot's link and sole corner frames, from the robot file the run attached."""
    for attachment in reversed(run.attachments):
        if not attachment.name.endswith((".yaml", ".yml")):
            continue
        try:
            spec = yaml.safe_load(attachment.data)
        except yaml.YAMLError:
            continue
        feet = spec.get("feet") if isinstance(spec, dict) else None
        if isinstance(feet, dict):
            return {str(name): (str(foot.get("link", name)),
                                [str(c) for c in foot.get("corners", [])])
                    for name, foot in feet.items() if isinstance(foot, dict)}
    return {}


def _limits_from_json(raw: str, names: Iterable[str]) -> dict[str, float]:
    value = json.loads(raw)
    if isinstance(value, dict):
        pairs = value.items()
    elif isinstance(value, list):
        pairs = zip(names, value, strict=False)
    else:
        raise ValueError("effort_limits is neither an object nor an array")
    return {str(k): float(v) for k, v in pairs if v is not None and float(v) > 0}


def _limits_from_urdf(data: bytes) -> dict[str, float]:
    root = ET.fromstring(data)
    limits = {}
    for joint in root.iter("joint"):
        limit = joint.find("limit")
        if joint.get("type") in ("revolute", "continuous", "prismatic") and limit is not None:
            effort = float(limit.get("effort", "0"))
            if effort > 0:
                limits[str(joint.get("name"))] = effort
    return limits


def effort_limits(run: RunData) -> tuple[dict[str, float], str | None, str | None]:
    """Joint effort limits [N m or N], where they came from, and why none were found.

    Metadata `robot.effort_limits` (JSON: {joint: limit}, or a list in the order of metadata
    `robot.joint_names`, else of /joint_states) wins; otherwise the URDF's `<limit effort>`.
    """
    robot = run.metadata.get("robot", {})
    names: list[str] = run.joint_states.names if run.joint_states is not None else []
    problems = []
    if robot.get("joint_names"):
        try:
            names = [str(n) for n in json.loads(robot["joint_names"])]
        except (ValueError, TypeError) as error:
            problems.append(f"metadata robot.joint_names unreadable ({error})")
    raw = robot.get("effort_limits")
    if raw:
        try:
            limits = _limits_from_json(raw, names)
            if limits:
                return limits, "metadata robot.effort_limits", None
        except (ValueError, TypeError) as error:
            problems.append(f"metadata robot.effort_limits unreadable ({error})")
    urdf = run.attachment(is_urdf)
    if urdf is not None:
        try:
            limits = _limits_from_urdf(urdf.data)
            if limits:
                return limits, f"attachment {urdf.name}", None
            problems.append(f"attachment {urdf.name} has no effort limits")
        except ET.ParseError as error:
            problems.append(f"attachment {urdf.name} is not valid XML ({error})")
    if not problems:
        problems.append("no metadata robot.effort_limits and no URDF attachment")
    return {}, None, "; ".join(problems)
