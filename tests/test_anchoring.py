"""The body's place when only the feet carry it, the model resync, and where a swing aims.

Synthetic planned poses on the Atlas model: the expected shifts are recomputed here from the
forces and displacements the test itself sets, not read from the generator.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from contactplan.control.anchoring import feet_only, foot_anchor_shift, normal_force_shares
from contactplan.control.reference import (
    PlannedContact,
    PlannedPose,
    ReferenceGenerator,
    Segment,
    Window,
)
from contactplan.model.robot import RobotModel
from contactplan.spec.project import load_task
from contactplan.spec.robot import RobotSpec
from contactplan.spec.task import SwingMotion

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "atlas" / "atlas.urdf"
UP = np.array([0.0, 0.0, 1.0])


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    spec = RobotSpec.model_validate(yaml.safe_load((URDF.parent / "robot.yaml").read_text()))
    return RobotModel(URDF, spec)


def _pose(robot: RobotModel, name: str, q: np.ndarray, forces: dict[str, float]) -> PlannedPose:
    """A planned pose with the given normal force on each contact (feet planar, else point)."""
    assert robot.spec is not None
    robot.update(q)
    contacts = {}
    frames = {}
    for contact, force in forces.items():
        planar = contact in robot.spec.feet
        frame = robot.spec.feet[contact].sole if planar else robot.frame_of(contact)
        contacts[contact] = PlannedContact(contact, "planar" if planar else "point", frame, UP,
                                           [{"force": [0.0, 0.0, force], "normal": UP.tolist(),
                                             "frame": frame, "surface": "ground.top"}])
    for spec in robot.spec.feet.values():
        frames[spec.sole] = (robot.position(spec.sole), robot.rotation(spec.sole))
    chest = robot.frame_of("chest")
    frames[chest] = (robot.position(chest), robot.rotation(chest))
    return PlannedPose(name, q.copy(), np.zeros(robot.nv - 6), contacts, robot.com(),
                       robot.rotation(robot.spec.torso_link), frames)


def _generator(robot: RobotModel, poses: list[PlannedPose]) -> ReferenceGenerator:
    task = load_task(ROOT / "tests" / "data" / "squat_task.yaml").task
    return ReferenceGenerator(robot, poses, [None] * len(poses), task)


def _move(duration: float = 4.0) -> Segment:
    return Segment("transition", 0, duration, [], [(0.0, "a"), (duration, "b")])


def _standing(robot: RobotModel, x: float = 0.0) -> np.ndarray:
    q = robot.neutral()
    q[0] = x
    q[2] = 0.9
    return q


def test_shares_and_shift_are_force_weighted_means() -> None:
    contacts = {"l_foot": PlannedContact("l_foot", "planar", "l", UP, [
        {"force": [5.0, 0.0, 100.0], "normal": [0.0, 0.0, 1.0]},
        {"force": [0.0, 0.0, 200.0], "normal": [0.0, 0.0, 1.0]}]),
        "r_foot": PlannedContact("r_foot", "planar", "r", UP, [
            {"force": [0.0, 0.0, 900.0], "normal": [0.0, 0.0, 1.0]}])}
    shares = normal_force_shares(contacts)
    assert shares == pytest.approx({"l_foot": 0.25, "r_foot": 0.75})
    planned = {"l_foot": np.zeros(3), "r_foot": np.ones(3)}
    measured = {"l_foot": np.array([0.04, 0.0, 0.0]), "r_foot": np.array([1.0, 1.08, 1.0])}
    np.testing.assert_allclose(foot_anchor_shift(shares, planned, measured),
                               [0.01, 0.06, 0.0])
    # a foot without a measurement counts as where the plan has it
    np.testing.assert_allclose(foot_anchor_shift(shares, planned, {"r_foot": measured["r_foot"]}),
                               [0.0, 0.06, 0.0])
    assert feet_only(contacts, {"l_foot", "r_foot"})
    assert not feet_only({**contacts, "chest": None}, {"l_foot", "r_foot"})
    assert not feet_only({}, {"l_foot", "r_foot"})


def test_a_feet_only_phase_places_the_body_relative_to_the_real_feet(robot: RobotModel) -> None:
    a = _pose(robot, "on_the_bar", _standing(robot), {"l_foot": 700, "r_foot": 700, "chest": 100})
    b = _pose(robot, "stand", _standing(robot, 0.05), {"l_foot": 375, "r_foot": 1125})
    generator = _generator(robot, [a, b])
    moved = {"l_foot": np.array([0.02, 0.12, 0.0]), "r_foot": np.array([0.03, 0.10, 0.0])}
    soles = {foot: b.frames[robot.spec.feet[foot].sole][0] + d for foot, d in moved.items()}
    generator.measure_soles = lambda: soles
    generator.foot_forces = {"l_foot": 600.0, "r_foot": 800.0}
    held_off = np.array([0.0, 0.09, 0.0])  # the body is 9 cm off the plan's place
    generator.pelvis_estimate = a.q[:3] + held_off
    expected = 0.25 * moved["l_foot"] + 0.75 * moved["r_foot"]

    start, _, _ = generator.transition(_move(), 0.0)
    np.testing.assert_allclose(start.pelvis, a.q[:3] + held_off, atol=1e-12)  # no lurch
    assert generator.resync_requested == 0
    end, _, _ = generator.transition(_move(), 4.0)
    np.testing.assert_allclose(end.pelvis, b.q[:3] + expected, atol=1e-12)
    np.testing.assert_allclose(end.com, b.com + expected, atol=1e-12)
    hold, _, _ = generator.hold(1)
    np.testing.assert_allclose(hold.pelvis, b.q[:3] + expected, atol=1e-12)
    np.testing.assert_allclose(hold.com, b.com + expected, atol=1e-12)
    # the blend is smooth: half way it is between the two, with a rate towards the end
    half, _, _ = generator.transition(_move(), 2.0)
    np.testing.assert_allclose(half.pelvis, 0.5 * (a.q[:3] + held_off + b.q[:3] + expected),
                               atol=1e-12)


def test_a_foot_in_the_air_and_a_phase_with_other_contacts(robot: RobotModel) -> None:
    a = _pose(robot, "a", _standing(robot), {"l_foot": 700, "r_foot": 700, "chest": 100})
    b = _pose(robot, "b", _standing(robot), {"l_foot": 500, "r_foot": 500})
    generator = _generator(robot, [a, b])
    soles = {foot: b.frames[robot.spec.feet[foot].sole][0] + [0.0, 0.1, 0.0]
             for foot in robot.spec.feet}
    generator.measure_soles = lambda: soles
    generator.foot_forces = {"l_foot": 900.0, "r_foot": 0.0}  # the right foot is unloaded
    generator.transition(_move(), 0.0)
    np.testing.assert_allclose(generator.anchors[1], [0.0, 0.05, 0.0], atol=1e-12)

    # into a phase the chest still holds: no shift, no resync, the plan's world place
    c = _pose(robot, "c", _standing(robot, 0.05), {"l_foot": 700, "r_foot": 700, "chest": 100})
    generator = _generator(robot, [a, c])
    generator.measure_soles = lambda: soles
    generator.foot_forces = {"l_foot": 900.0, "r_foot": 900.0}
    generator.pelvis_estimate = a.q[:3] + 0.1
    end, _, _ = generator.transition(_move(), 4.0)
    np.testing.assert_allclose(end.pelvis, c.q[:3], atol=1e-12)
    assert generator.resync_requested is None


def test_move_targets_carries_held_feet_with_the_model_frame(robot: RobotModel) -> None:
    a = _pose(robot, "a", _standing(robot), {"l_foot": 700, "r_foot": 700})
    generator = _generator(robot, [a, a])
    sole = robot.spec.feet["l_foot"].sole
    planned, planned_rotation = a.frames[sole]
    generator.offsets[sole] = np.array([0.01, -0.02, 0.0])
    turn = pin.rpy.rpyToMatrix(np.array([0.02, -0.03, 0.08]))
    move = np.array([0.05, -0.09, 0.01])
    before = planned + generator.offsets[sole]
    generator.move_targets(0, turn, move)
    np.testing.assert_allclose(planned + generator.offsets[sole], turn @ before + move,
                               atol=1e-12)
    np.testing.assert_allclose(generator.rotation_offsets[sole] @ planned_rotation,
                               turn @ planned_rotation, atol=1e-12)
    hold, _, _ = generator.hold(0)  # and the hold's target is there
    np.testing.assert_allclose(hold.points[sole].position, turn @ before + move, atol=1e-12)
    # a held foot that never had an offset moves with the frame too
    right = robot.spec.feet["r_foot"].sole
    np.testing.assert_allclose(hold.points[right].position, turn @ a.frames[right][0] + move,
                               atol=1e-12)


def _swing_setup(robot: RobotModel) -> tuple[ReferenceGenerator, Segment, str, np.ndarray]:
    a = _pose(robot, "a", _standing(robot), {"l_foot": 700, "r_foot": 700})
    b = _pose(robot, "b", _standing(robot), {"l_foot": 700, "r_foot": 700})
    sole = robot.spec.feet["r_foot"].sole
    target = b.frames[sole][0] + np.array([0.2, 0.0, 0.0])
    b.frames[sole] = (target, b.frames[sole][1])
    generator = _generator(robot, [a, b])
    swing = SwingMotion(swing="r_foot", duration=2.0, clearance=0.05)
    segment = Segment("transition", 0, 3.0, [Window(swing, 0.0, 2.0)],
                      [(0.0, "a"), (3.0, "b")], moving=["r_foot"])
    return generator, segment, sole, target


def test_a_swing_aims_at_its_world_place_in_the_model_frame_of_lift_off(
        robot: RobotModel) -> None:
    generator, segment, sole, target = _swing_setup(robot)
    generator.foot_forces = {"l_foot": 1400.0, "r_foot": 0.0}
    turn = pin.rpy.rpyToMatrix(np.array([0.0, 0.0, 0.05]))
    move = np.array([0.0, 0.09, 0.0])
    generator.model_drift = lambda: (turn, move)
    generator.transition(segment, 0.0)  # lift-off: the aim is fixed here
    generator.model_drift = lambda: (np.eye(3), np.zeros(3))  # later drift: no effect
    late, _, _ = generator.transition(segment, 2.0 - 1e-6)
    np.testing.assert_allclose(late.points[sole].position, turn @ target + move, atol=1e-6)
    np.testing.assert_allclose(late.points[sole].rotation,
                               turn @ generator.poses[1].frames[sole][1], atol=1e-5)


def test_an_early_touchdown_needs_a_lift_off_first(robot: RobotModel) -> None:
    loaded = {"l_foot": 1400.0, "r_foot": 300.0}  # above the touch force
    # a foot that never left its surface (dragged, still loaded) does not 'land' mid-air
    generator, segment, sole, target = _swing_setup(robot)
    generator.foot_forces = dict(loaded)
    for t in np.arange(0.0, 1.6, 0.1):
        generator.transition(segment, float(t))
    assert (0, sole) not in generator._landed
    late, _, _ = generator.transition(segment, 1.999)
    np.testing.assert_allclose(late.points[sole].position, target, atol=2e-3)  # still aiming

    # lifted off, then loaded again past half the swing: it touched down there
    generator, segment, sole, target = _swing_setup(robot)
    generator.foot_forces = {"l_foot": 1400.0, "r_foot": 0.0}
    for t in np.arange(0.0, 1.0, 0.1):
        generator.transition(segment, float(t))
    generator.foot_forces = dict(loaded)
    touch, _, _ = generator.transition(segment, 1.2)
    assert (0, sole) in generator._landed
    after, _, _ = generator.transition(segment, 1.9)
    np.testing.assert_allclose(after.points[sole].position, touch.points[sole].position,
                               atol=1e-12)
    assert np.linalg.norm(after.points[sole].position - target) > 0.01  # short of the target


def test_with_sole_estimates_lift_off_is_the_sole_rising(robot: RobotModel) -> None:
    """A dragged foot whose force dips below the touch force has not lifted off; one whose
    estimated sole has risen 2 cm has."""
    generator, segment, sole, target = _swing_setup(robot)
    height = {"z": 0.0}
    start = generator.poses[0].frames[sole][0]
    generator.measure_soles = lambda: {"r_foot": start + [0.0, 0.0, height["z"]],
                                       "l_foot": np.zeros(3)}
    for k, t in enumerate(np.arange(0.0, 1.6, 0.1)):
        generator.foot_forces = {"l_foot": 1400.0, "r_foot": 50.0 if k % 2 else 300.0}
        generator.transition(segment, float(t))
    assert (0, sole) not in generator._landed  # dragged: no early touchdown

    generator, segment, sole, target = _swing_setup(robot)
    generator.measure_soles = lambda: {"r_foot": start + [0.0, 0.0, height["z"]],
                                       "l_foot": np.zeros(3)}
    generator.foot_forces = {"l_foot": 1400.0, "r_foot": 300.0}
    generator.transition(segment, 0.0)  # lift-off: the sole's start height
    height["z"] = 0.02
    generator.transition(segment, 0.5)
    generator.transition(segment, 1.2)
    assert (0, sole) in generator._landed
