"""A contact that a transition releases stays planted while the body shifts onto the others.

Seated Atlas, hip on a seat and feet on the floor: the transition first moves the body onto
its support pose (the torso leaned over the thighs), then lifts the hip. Run closed on the
online QP (its own base as the estimate, no emulator), the QP's model must keep the hip
where the plan has it until the release starts: a model that rises off the seat on its feet
while the real hip still rests on it commands joints the real body cannot follow (the car
egress stand-up did exactly that). The positions are rebuilt with pinocchio from the QP's
configuration, not read from the controller's targets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin
from atlas_poses import URDF, atlas_legs_bent

from contactplan.control.qp import OnlinePoseOptimizer
from contactplan.control.reference import (
    PlannedContact,
    PlannedPose,
    ReferenceGenerator,
    Segment,
    Window,
)
from contactplan.model.robot import RobotModel
from contactplan.spec.project import load_task
from contactplan.spec.task import ControllerSpec, ReleaseMotion

ROOT = Path(__file__).resolve().parents[1]
UP = np.array([0.0, 0.0, 1.0])
SHIFT, RELEASE = 2.0, 1.0  # s: onto the support pose, then the hip lifts


def _pose(robot: RobotModel, name: str, q: np.ndarray, contacts: list[str]) -> PlannedPose:
    assert robot.spec is not None
    robot.update(q)
    planned, frames = {}, {}
    for contact in contacts:
        planar = contact in robot.spec.feet
        frame = robot.spec.feet[contact].sole if planar else robot.frame_of(contact)
        planned[contact] = PlannedContact(contact, "planar" if planar else "point", frame, UP,
                                          [{"force": [0.0, 0.0, 100.0], "normal": UP.tolist(),
                                            "frame": frame, "surface": "seat.top"}])
    for frame in (robot.frame_of("pelvis_bottom"), *(f.sole for f in robot.spec.feet.values())):
        frames[frame] = (robot.position(frame).copy(), robot.rotation(frame).copy())
    return PlannedPose(name, q.copy(), np.zeros(robot.nv - 6), planned, robot.com().copy(),
                       robot.rotation(robot.spec.torso_link).copy(), frames)


def _hip_during_shift() -> tuple[float, float, bool]:
    """The QP model's largest hip displacement during the shift [m], how far its centre of
    mass came towards the support pose's (share of the planned distance), and whether the
    hip is still held once the shift is over."""
    robot, spec, seated = atlas_legs_bent(-1.5559, 2.15, -0.55)
    leaning = seated.copy()
    leaning[7 + robot.joint_index("back_bky")] = 0.45  # the support pose: torso forward
    feet = list(spec.feet)
    a = _pose(robot, "seated", seated, ["pelvis_bottom", *feet])
    support = _pose(robot, "seated/support", leaning, ["pelvis_bottom", *feet])
    b = _pose(robot, "up", leaning, feet)
    task = load_task(ROOT / "tests" / "data" / "squat_task.yaml").task
    generator = ReferenceGenerator(robot, [a, b], [support, None], task)
    release = ReleaseMotion(release="pelvis_bottom", retreat=0.03, duration=RELEASE)
    end = SHIFT + RELEASE
    segment = Segment("transition", 0, end + 1.0, [Window(release, SHIFT, end)],
                      [(0.0, "a"), (SHIFT, "support"), (end, "support"), (end + 1.0, "b")],
                      moving=["pelvis_bottom"])
    qp = OnlinePoseOptimizer(robot, ControllerSpec())
    qp.reset(seated)
    model = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    data = model.createData()
    hip = model.getFrameId(robot.frame_of("pelvis_bottom"))

    def hip_position(q: np.ndarray) -> np.ndarray:
        pin.framesForwardKinematics(model, data, q)
        return data.oMf[hip].translation.copy()

    start = hip_position(seated)
    worst, held_after = 0.0, False
    for k in range(int(end / qp.dt)):
        t = k * qp.dt
        reference, support_names, _ = generator.transition(segment, t)
        hard = frozenset(a.contacts.get(n, b.contacts.get(n)).frame for n in support_names)
        qp.step(reference, qp.q[:3], qp.q[3:7], np.zeros(3), np.zeros(3), hard)
        if t >= SHIFT:
            held_after |= "pelvis_bottom" in support_names
        else:
            worst = max(worst, float(np.linalg.norm(hip_position(qp.q) - start)))
            robot.update(qp.q)
            com = robot.com().copy()
    towards = float(np.dot(com - a.com, support.com - a.com) / np.sum((support.com - a.com) ** 2))
    return worst, towards, held_after


def test_the_hip_stays_on_its_seat_until_its_release() -> None:
    moved, towards, held_after = _hip_during_shift()
    assert moved < 1e-3  # planted, while the body leans onto its support pose
    assert towards > 0.8  # ... and the lean happened
    assert not held_after  # then it is let go
