"""Load a task with its robot and environment files, and cross-check the three.

Each file is validated on its own by its pydantic model; then the names one file uses are
looked up in the others (robot points in the URDF, surfaces in the environment, phases in
the transitions), so a misspelt name is caught before any planning starts.
"""

from __future__ import annotations

import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from contactplan.spec.environment import FACES, BodySpec, EnvironmentSpec
from contactplan.spec.errors import Problem, SpecError, closest
from contactplan.spec.robot import RobotSpec
from contactplan.spec.task import (
    ContactSpec,
    ReleaseMotion,
    RotateFootMotion,
    SwingMotion,
    TaskSpec,
)
from contactplan.spec.urdf_info import UrdfInfo, read_urdf
from contactplan.spec.urdf_source import locate_urdf, prepare_urdf
from contactplan.spec.validate import validate_source
from contactplan.spec.yaml_source import Loc, YamlSource, load_yaml


@dataclass
class LoadedTask:
    """A validated task with its robot, environment and URDF, and where each came from."""

    task: TaskSpec
    robot: RobotSpec
    environment: EnvironmentSpec
    urdf: UrdfInfo
    task_path: Path
    robot_path: Path
    environment_path: Path
    urdf_path: Path  # the URDF every engine loads (a prepared copy: see spec/urdf_source.py)
    sources: dict[str, YamlSource] = field(default_factory=dict)

    def files(self) -> list[Path]:
        """Every input file, for content hashing and log attachments."""
        return [self.task_path, self.robot_path, self.environment_path, self.urdf_path]


def surface_extents(body: BodySpec, face: str) -> tuple[float, float]:
    """Half extents (u, v) of a box face."""
    assert body.size is not None
    sx, sy, sz = (s / 2 for s in body.size)
    return {"top": (sx, sy), "bottom": (sx, sy), "front": (sy, sz), "back": (sy, sz),
            "left": (sx, sz), "right": (sx, sz)}[face]


def surface_names(env: EnvironmentSpec) -> dict[str, tuple[float, float]]:
    """Every contact surface of the environment and its half extents (u, v)."""
    names: dict[str, tuple[float, float]] = {}
    if env.ground is not None:
        names["ground.top"] = (1.0e3, 1.0e3)
    for body in env.bodies:
        if body.shape == "box" and not body.obstacle:
            for face in FACES:
                names[f"{body.name}.{face}"] = surface_extents(body, face)
    return names


class _Checker:
    """Collects cross-file problems with positions in the file they belong to."""

    def __init__(self) -> None:
        self.problems: list[Problem] = []

    def name(self, source: YamlSource, loc: Loc, value: str, valid: list[str] | set[str],
             what: str) -> bool:
        if value in valid:
            return True
        self.problems.append(
            source.problem(loc, f"unknown {what} '{value}'", closest(value, valid))
        )
        return False

    def add(self, source: YamlSource, loc: Loc, message: str) -> None:
        self.problems.append(source.problem(loc, message))


def _check_robot(c: _Checker, src: YamlSource, robot: RobotSpec, urdf: UrdfInfo) -> None:
    links = set(urdf.links)
    c.name(src, ("base_link",), robot.base_link, links, "URDF link")
    c.name(src, ("torso_link",), robot.torso_link, links, "URDF link")
    for point, frame in robot.points.items():
        c.name(src, ("points", point), frame, links, "URDF frame")
    for foot, spec in robot.feet.items():
        for key in ("link", "sole", "toe"):
            c.name(src, ("feet", foot, key), getattr(spec, key), links, "URDF frame")
        for i, corner in enumerate(spec.corners):
            c.name(src, ("feet", foot, "corners", i), corner, links, "URDF frame")
    for hand, frame in robot.hands.items():
        c.name(src, ("hands", hand), frame, links, "URDF frame")
    patterns = []
    for i, group in enumerate(robot.servo):
        try:
            with warnings.catch_warnings():  # "possible nested set" and the like: not errors
                warnings.simplefilter("ignore", FutureWarning)
                patterns.append(re.compile(group.joints))
        except re.error as exc:
            c.add(src, ("servo", i, "joints"), f"invalid regular expression: {exc}")
    for joint in urdf.actuated:
        if patterns and not any(p.fullmatch(joint.name) for p in patterns):
            c.add(src, ("servo",), f"no servo group matches joint '{joint.name}'")


def _check_environment(c: _Checker, src: YamlSource, env: EnvironmentSpec) -> None:
    seen: set[str] = set()
    for i, body in enumerate(env.bodies):
        if body.name in seen or body.name == "ground":
            c.add(src, ("bodies", i, "name"), f"duplicate body name '{body.name}'")
        seen.add(body.name)
    surfaces = surface_names(env)
    for name, region in env.regions.items():
        if c.name(src, ("regions", name, "surface"), region.surface, surfaces, "surface"):
            _inside(c, src, ("regions", name), region.center, region.size,
                    surfaces[region.surface])


def _inside(c: _Checker, src: YamlSource, loc: Loc, center: tuple[float, float],
            size: tuple[float, float] | None, half: tuple[float, float]) -> None:
    size = size or (0.0, 0.0)
    for k, axis in enumerate("uv"):
        if abs(center[k]) + size[k] / 2 > half[k] + 1e-9:
            c.add(src, loc, f"lies outside its surface along {axis} "
                            f"(|{center[k]:g}| + {size[k] / 2:g} > {half[k]:g} m)")


def _point_names(robot: RobotSpec) -> set[str]:
    return set(robot.points) | set(robot.hands)


def _check_contact(c: _Checker, src: YamlSource, loc: Loc, contact: ContactSpec,
                   robot: RobotSpec, env: EnvironmentSpec,
                   surfaces: dict[str, tuple[float, float]]) -> None:
    if contact.kind == "planar":
        c.name(src, (*loc, "point"), contact.point, set(robot.feet), "foot (planar contact)")
    else:
        c.name(src, (*loc, "point"), contact.point, _point_names(robot), "robot point")
    if contact.anchor is not None:
        c.name(src, (*loc, "anchor"), contact.anchor, _point_names(robot), "robot point")
    if not c.name(src, (*loc, "surface"), contact.surface, surfaces, "surface"):
        return
    half = surfaces[contact.surface]
    if contact.at is not None:
        _inside(c, src, (*loc, "at"), contact.at, None, half)
    region = contact.region
    if region is None:
        return
    if region.name is not None:
        if c.name(src, (*loc, "region", "name"), region.name, set(env.regions), "region"):
            env_region = env.regions[region.name]
            if env_region.surface != contact.surface:
                c.add(src, (*loc, "region", "name"),
                      f"region '{region.name}' lies on '{env_region.surface}', "
                      f"not on the contact's surface '{contact.surface}'")
    else:
        _inside(c, src, (*loc, "region"), region.center or (0.0, 0.0), region.size, half)


def _check_task(c: _Checker, src: YamlSource, task: TaskSpec, robot: RobotSpec,
                env: EnvironmentSpec, urdf: UrdfInfo) -> None:
    surfaces = surface_names(env)
    joints = {j.name: j for j in urdf.actuated}
    links = set(urdf.links)
    phase_names: list[str] = []
    for p, phase in enumerate(task.phases):
        ploc: Loc = ("phases", p)
        if phase.name in phase_names:
            c.add(src, (*ploc, "name"), f"duplicate phase name '{phase.name}'")
        used: set[str] = set()
        for k, contact in enumerate(phase.contacts):
            if contact.point in used:
                c.add(src, (*ploc, "contacts", k, "point"),
                      f"'{contact.point}' has two contacts in this phase")
            used.add(contact.point)
            _check_contact(c, src, (*ploc, "contacts", k), contact, robot, env, surfaces)
        for n, nominal in enumerate(phase.nominal):
            nloc: Loc = (*ploc, "nominal", n)
            if nominal.like is not None:
                c.name(src, (*nloc, "like"), nominal.like, phase_names, "earlier phase")
            elif p == 0 and nominal.base is None:
                c.add(src, nloc, "a nominal pose of the first phase needs a 'base' pose "
                                 "(there is no earlier phase to take it from)")
            for name, value in nominal.joints.items():
                if not c.name(src, (*nloc, "joints", name), name, joints, "joint"):
                    continue
                j = joints[name]
                if j.lower is not None and j.upper is not None and not (
                    j.lower - 1e-9 <= value <= j.upper + 1e-9
                ):
                    c.add(src, (*nloc, "joints", name),
                          f"{value:g} rad is outside the joint limits [{j.lower:g}, {j.upper:g}]")
        costs = phase.costs
        for name in costs.orientation:
            c.name(src, (*ploc, "costs", "orientation", name), name,
                   links | _point_names(robot) | set(robot.feet), "link or point")
        for name in costs.contact_force:
            c.name(src, (*ploc, "costs", "contact_force", name), name, used,
                   "contact of this phase")
        for h, hinge in enumerate(costs.keep_out):
            c.name(src, (*ploc, "costs", "keep_out", h, "point"), hinge.point,
                   _point_names(robot), "robot point")
        valid_paths = {"nominal"} | {f"orientation.{k}" for k in costs.orientation}
        valid_paths |= {f"contact_force.{k}" for k in costs.contact_force}
        for key in phase.on_torque_limit.raise_:
            c.name(src, (*ploc, "on_torque_limit", "raise", key), key, valid_paths, "cost path")
        phase_names.append(phase.name)
    _check_transitions(c, src, task, robot)
    for name, surface in task.success.final_contacts.items():
        loc: Loc = ("success", "final_contacts", name)
        c.name(src, loc, name, set(robot.feet) | _point_names(robot), "foot or point")
        c.name(src, loc, surface, surfaces, "surface")
    for i, point in enumerate(task.connectivity.points or []):
        c.name(src, ("connectivity", "points", i), point,
               _point_names(robot) | set(robot.feet), "robot point")


def _check_transitions(c: _Checker, src: YamlSource, task: TaskSpec, robot: RobotSpec) -> None:
    index = {phase.name: i for i, phase in enumerate(task.phases)}
    seen: set[str] = set()
    movable = set(robot.feet) | _point_names(robot)
    for t, transition in enumerate(task.transitions):
        loc: Loc = ("transitions", t)
        ok = c.name(src, (*loc, "from"), transition.from_, set(index), "phase")
        ok = c.name(src, (*loc, "to"), transition.to, set(index), "phase") and ok
        if ok and index[transition.to] != index[transition.from_] + 1:
            c.add(src, (*loc, "to"), f"'{transition.to}' does not follow '{transition.from_}' "
                                     "(transitions join consecutive phases)")
        if transition.from_ in seen:
            c.add(src, (*loc, "from"), f"a second transition from '{transition.from_}'")
        seen.add(transition.from_)
        for m, motion in enumerate(transition.motions):
            for key, value in (("swing", getattr(motion, "swing", None)),
                               ("rotate_foot", getattr(motion, "rotate_foot", None)),
                               ("release", getattr(motion, "release", None))):
                if value is not None:
                    valid = set(robot.feet) if key == "rotate_foot" else movable
                    c.name(src, (*loc, "motions", m, key), value, valid, "foot or point")
            if ok and isinstance(motion, SwingMotion | ReleaseMotion | RotateFootMotion):
                _check_motion_contacts(c, src, (*loc, "motions", m), motion, task,
                                       index[transition.from_], index[transition.to])
        for foot in transition.done_when.force_above:
            c.name(src, (*loc, "done_when", "force_above", foot), foot, set(robot.feet), "foot")


def _check_motion_contacts(c: _Checker, src: YamlSource, loc: Loc,
                           motion: SwingMotion | ReleaseMotion | RotateFootMotion,
                           task: TaskSpec, i_from: int, i_to: int) -> None:
    before = {k.point for k in task.phases[i_from].contacts}
    after = {k.point for k in task.phases[i_to].contacts}
    if isinstance(motion, SwingMotion) and motion.swing not in after:
        c.add(src, loc, f"'{motion.swing}' swings to a contact of '{task.phases[i_to].name}', "
                        "but that phase has no contact for it")
    if isinstance(motion, ReleaseMotion) and motion.release not in before:
        c.add(src, loc, f"'{motion.release}' is not in contact in '{task.phases[i_from].name}'")
    if isinstance(motion, RotateFootMotion) and motion.rotate_foot not in before & after:
        c.add(src, loc, f"'{motion.rotate_foot}' must be in contact in both phases to rotate")


def load_task(task_path: str | Path) -> LoadedTask:
    """Load and cross-check a task, its robot and environment; raise `SpecError` if invalid."""
    task_path = Path(task_path)
    task_src = load_yaml(task_path)
    task = validate_source(TaskSpec, task_src)
    robot_path = (task_path.parent / task.robot).resolve()
    env_path = (task_path.parent / task.environment).resolve()
    problems: list[Problem] = []
    robot_src = env_src = None
    robot = env = None
    for loc, path in ((("robot",), robot_path), (("environment",), env_path)):
        if not path.is_file():
            problems.append(task_src.problem(loc, f"file not found: {path}"))
    if problems:
        raise SpecError(problems)
    robot_src = load_yaml(robot_path)
    env_src = load_yaml(env_path)
    for model, source in ((RobotSpec, robot_src), (EnvironmentSpec, env_src)):
        try:
            if model is RobotSpec:
                robot = validate_source(RobotSpec, source)
            else:
                env = validate_source(EnvironmentSpec, source)
        except SpecError as exc:
            problems.extend(exc.problems)
    if problems or robot is None or env is None:
        raise SpecError(problems)
    urdf_path = prepare_urdf(robot, locate_urdf(robot, robot_path, robot_src), robot_src)
    try:
        urdf = read_urdf(urdf_path)
    except ValueError as exc:
        raise SpecError([robot_src.problem(("urdf",), f"{urdf_path}: {exc}")]) from None
    checker = _Checker()
    _check_robot(checker, robot_src, robot, urdf)
    _check_environment(checker, env_src, env)
    _check_task(checker, task_src, task, robot, env, urdf)
    if checker.problems:
        raise SpecError(checker.problems)
    return LoadedTask(task, robot, env, urdf, task_path.resolve(), robot_path, env_path,
                      urdf_path, {"task": task_src, "robot": robot_src, "environment": env_src})
