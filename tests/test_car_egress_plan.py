"""The car egress plan, checked by oracles that share no code with the planner.

Pinocchio recomputes the statics of every pose the controller will pass through (the chosen
sequence, the support poses and the via poses); PyBullet, with the environment's true
primitives rather than the planner's spheres, measures how close the straight blends and
the blends through via poses come to the vehicle; plain geometry checks that the feet never
overlap and that kept feet do not slide.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest
from plan_oracle import assert_static_equilibrium, transition_records, urdf_model
from scipy.spatial import ConvexHull

from contactplan.emulator.world import RobotBody, build_environment
from contactplan.plan.planfile import cached_plan_path, write_plan
from contactplan.plan.planner import plan_task
from contactplan.spec.project import LoadedTask, load_task

TASK = Path(__file__).resolve().parents[1] / "tasks" / "car_egress.yaml"
SUPPORT = {"floor_pan", "platform", "ground", "dash_bar", "seat_jig"}  # surfaces touched


@pytest.fixture(scope="module")
def loaded() -> LoadedTask:
    return load_task(TASK)


@pytest.fixture(scope="module")
def plan(loaded: LoadedTask) -> dict:
    document, _ = plan_task(loaded, workers=2)
    # cached as `contactplan plan` caches it (same files, same planner: the same plan): the
    # end-to-end run (tests/test_car_egress_run.py) reuses it when it starts after this, and
    # plans the task itself when it does not (alone, or first on another xdist worker)
    write_plan(document, cached_plan_path(loaded))
    return document


def _chosen(plan: dict) -> list[dict]:
    by_id = {c["id"]: c for phase in plan["phases"] for c in phase["candidates"]}
    return [by_id[n] for n in plan["sequence"]]


def test_every_pose_on_the_way_is_balanced(plan: dict) -> None:
    model, data = urdf_model(plan)
    records = [r for r in _chosen(plan) + transition_records(plan) if r["feasible"]]
    for record in records:
        assert_static_equilibrium(model, data, record, plan["joint_names"])
    assert len(records) >= len(plan["sequence"]) + 4


def _sole_polygon(model: pin.Model, data: pin.Data, record: dict, foot: str) -> np.ndarray:
    pin.framesForwardKinematics(model, data, np.array(record["q"]))
    frames = [c["frame"] for c in record["contacts"] if c["contact"] == foot]
    return np.array([data.oMf[model.getFrameId(f)].translation[:2] for f in frames])


def _separated(a: np.ndarray, b: np.ndarray) -> bool:
    """Separating-axis test of two convex polygons (vertices in order)."""
    for poly in (a, b):
        for i in range(len(poly)):
            edge = poly[(i + 1) % len(poly)] - poly[i]
            axis = np.array([-edge[1], edge[0]])
            if (a @ axis).max() < (b @ axis).min() or (b @ axis).max() < (a @ axis).min():
                return True
    return False


def test_the_feet_never_overlap(plan: dict) -> None:
    model, data = urdf_model(plan)
    for record in _chosen(plan):
        feet = {c["contact"] for c in record["contacts"] if c["contact"] in ("l_foot", "r_foot")}
        if feet == {"l_foot", "r_foot"}:
            left = _sole_polygon(model, data, record, "l_foot")
            right = _sole_polygon(model, data, record, "r_foot")
            assert _separated(left, right), record["id"]


class _Scene(NamedTuple):
    """PyBullet with the task's environment and robot: its client, the robot, the scene's
    bodies (id -> name) and the robot's links (name -> index)."""

    cid: int
    robot: RobotBody
    bodies: dict[int, str]
    links: dict[str, int]

    def body(self, name: str) -> int:
        return next(b for b, n in self.bodies.items() if n == name)

    def distance(self, q: list[float], link: str, body: str, reach: float = 0.2) -> float:
        """The closest distance of `link` to `body` with the robot at `q` (its base
        quaternion normalised) [m]."""
        placed = np.array(q)
        placed[3:7] /= np.linalg.norm(placed[3:7])
        self.robot.place(placed)
        points = p.getClosestPoints(self.robot.body, self.body(body), reach,
                                    linkIndexA=self.links[link], physicsClientId=self.cid)
        return min(pt[8] for pt in points)


@contextmanager
def _scene(loaded: LoadedTask) -> Iterator[_Scene]:
    cid = p.connect(p.DIRECT)
    try:
        bodies = build_environment(cid, loaded.environment)
        robot = RobotBody.load(cid, loaded.urdf_path)
        links = {p.getJointInfo(robot.body, j, physicsClientId=cid)[12].decode(): j
                 for j in range(p.getNumJoints(robot.body, physicsClientId=cid))}
        yield _Scene(cid, robot, bodies, links)
    finally:
        p.disconnect(cid)


def _clearance(cid: int, robot: RobotBody, bodies: dict[int, str], qs: list[np.ndarray]) -> float:
    worst = np.inf
    for q in qs:
        q = q.copy()
        q[3:7] /= np.linalg.norm(q[3:7])
        robot.place(q)
        for body, name in bodies.items():
            if name in SUPPORT:
                continue
            for point in p.getClosestPoints(robot.body, body, 0.2, physicsClientId=cid):
                worst = min(worst, point[8])
    return worst


def _line(qa: np.ndarray, qb: np.ndarray, n: int = 8) -> list[np.ndarray]:
    return [(1 - s) * qa + s * qb for s in np.linspace(0.0, 1.0, n + 1)[1:-1]]


def test_via_poses_keep_the_body_clearer_of_the_vehicle(loaded: LoadedTask, plan: dict) -> None:
    with _scene(loaded) as scene:
        cid, robot, bodies = scene.cid, scene.robot, scene.bodies
        chosen = _chosen(plan)
        gains = []
        for k, transition in enumerate(plan["transitions"]):
            ends = {"a": chosen[k]["q"], "b": chosen[k + 1]["q"]}
            if transition["support_pose"] is not None:
                ends["support"] = transition["support_pose"]["q"]
            for move in transition["via_poses"]:
                stops = [np.array(v["pose"]["q"]) for v in move["poses"]
                         if v["pose"]["feasible"]]
                if not stops:
                    continue
                first, last = move["move"].split(">")
                qa, qb = np.array(ends[first]), np.array(ends[last])
                straight = _clearance(cid, robot, bodies, _line(qa, qb))
                path = [qa, *stops, qb]
                through = _clearance(cid, robot, bodies, [
                    q for u, v in zip(path, path[1:], strict=False) for q in [*_line(u, v), v]])
                gains.append(through - straight)
        assert gains, "the car egress plan has via poses"
        assert min(gains) > -0.01  # never notably worse than the straight blend
        assert max(gains) > 0.005  # and better somewhere (by what a via must add)


def test_the_torso_rests_on_the_bar_without_sinking_into_it(loaded: LoadedTask,
                                                            plan: dict) -> None:
    """A point contact lets only the body around the point touch its surface: PyBullet's
    torso box, not the planner's spheres, stays out of the bar the chest leans on (a torso
    turned on the chest point sank its edge 4-7 cm into the bar before)."""
    with _scene(loaded) as scene:
        leaning = [r for r in _chosen(plan) + transition_records(plan)
                   if r["feasible"] and any(c["contact"] == "chest" for c in r["contacts"])]
        assert len(leaning) >= 3
        for record in leaning:
            assert scene.distance(record["q"], "utorso", "dash_bar", 0.1) > -0.015, record["id"]


def test_the_seated_swing_puts_the_thigh_into_the_seat_frame_and_pybullet_agrees(
        loaded: LoadedTask, plan: dict) -> None:
    """The plan's swing check follows each swing's arc with the limb, the body on its support
    pose, and measures the limb's closest approach (exact geometry): the seated right thigh
    ends 2-3 cm into the seat frame, deeper than in the landing pose itself (the emulator: the
    thigh presses on the frame with ~400 N as the foot lands short), and the left foot's swing
    stays clear. PyBullet, on the URDF's primitives, measures the same at that configuration
    within 2 mm."""
    seated = next(t for t in plan["transitions"] if t["from"] == "sit")["swing_checks"][0]
    left = next(t for t in plan["transitions"] if t["from"] == "move_right_inside")[
        "swing_checks"][0]
    assert seated["clearance_pair"] == "r_uleg/seat_frame"
    assert -0.04 < seated["clearance"] < seated["clearance_ends"] - 0.005
    assert left["clearance"] > 0.0
    with _scene(loaded) as scene:
        distance = scene.distance(seated["clearance_q"], "r_uleg", "seat_frame", 0.1)
        assert abs(distance - seated["clearance"]) < 0.002


def test_the_poses_close_to_an_obstacle_are_the_ones_pybullet_finds_close(
        loaded: LoadedTask, plan: dict) -> None:
    """Each pose the controller passes through records its exact clearance to the nearest
    obstacle; PyBullet, on the URDF's primitives, measures the same for that link and body
    within 2 mm, and the poses the plan reports (`close_to_obstacles`: inside half their
    phase's collision margin; the collision cost is a hinge) are those PyBullet puts there.
    On the committed task's plan they include the chosen `move_right_inside` pose, its head
    ~1 mm from the cage's front post (on the emulator the head rests on the post through
    the move right)."""
    from contactplan.cli import collision_margins
    from contactplan.plan.planfile import close_to_obstacles, passed_poses

    margins = collision_margins(loaded)
    reported = {p["pose"] for p in close_to_obstacles(plan, margins)}
    with _scene(loaded) as scene:
        measured = 0
        for record in passed_poses(plan):
            if record.get("obstacle_pair") is None:
                continue  # nothing within reach
            link, body = record["obstacle_pair"].split("/")
            distance = scene.distance(record["q"], link, body, 0.5)
            assert abs(distance - record["obstacle_clearance"]) < 0.002, record["id"]
            half = 0.5 * margins[record["id"].split("/")[0]]
            if abs(distance - half) > 0.002:
                assert (record["id"] in reported) == (distance < half), record["id"]
            measured += 1
        assert measured >= 10


def test_the_chest_lies_on_the_bar_face_not_above_it(loaded: LoadedTask, plan: dict) -> None:
    """A free point contact is on its face's rectangle, not merely its plane: pinocchio's
    chest frame, against the bar box of the environment file, is on the back face within
    1 mm in every leaning pose (the chest floated up to 4 cm above the 5 cm face before)."""
    model, data = urdf_model(plan)
    chest = model.getFrameId("chest")
    bar = next(b for b in loaded.environment.bodies if b.name == "dash_bar")
    assert not any(bar.rpy)
    half = 0.5 * np.asarray(bar.size)
    centre = np.asarray(bar.position)
    leaning = [r for r in _chosen(plan) + transition_records(plan)
               if r["feasible"] and any(c["contact"] == "chest" for c in r["contacts"])]
    assert len(leaning) >= 3
    for record in leaning:
        pin.framesForwardKinematics(model, data, np.array(record["q"]))
        x, y, z = data.oMf[chest].translation - centre
        assert x == pytest.approx(-half[0], abs=1e-3), record["id"]  # on the back face's plane
        assert abs(y) <= half[1] + 1e-3, record["id"]
        assert abs(z) <= half[2] + 1e-3, record["id"]  # and within its height


def test_a_support_pose_says_why_it_lost_its_force_margin(plan: dict) -> None:
    """Each support pose records whether the corner-force margin held and, when it did not,
    the verdict of the attempt with the margin (the user's first question about a support
    pose balanced on the edge of its feet); a pose that kept it has its corners pushing."""
    categories = ("contact:", "equilibrium:", "torque:", "joint_limits:", "collision:")
    supports = [t["support_pose"] for t in plan["transitions"] if t["support_pose"]]
    assert supports
    for support in supports:
        reasons = support["margin_violations"]
        assert bool(reasons) != support["margin"], support["id"]
        assert all(r.startswith(categories) for r in reasons), reasons
        margin_corners = [c for c in support["contacts"] if c["force_min"] > 0]
        assert bool(margin_corners) == support["margin"], support["id"]


def _inside_by(point: np.ndarray, corners: np.ndarray) -> float:
    """Signed distance of a 2-D point inside the convex hull of `corners` (negative outside)."""
    hull = ConvexHull(corners)
    return float(-np.max(hull.equations[:, :2] @ point + hull.equations[:, 2]))


def test_a_pose_on_its_feet_alone_keeps_its_centre_of_mass_inside_them(plan: dict) -> None:
    """Every support and via pose the body stops at on its feet alone has its centre of mass
    (pinocchio's, from q) over its soles by a margin, not on their edge: a via pose leaning
    out over the right sole's outer edge tipped the robot out of the cab before. The margin
    a force floor of m g / 16 per corner implies is well over a centimetre on Atlas' soles."""
    model, data = urdf_model(plan)
    standing = [r for r in transition_records(plan)
                if r["feasible"] and r.get("margin", True)
                and {c["contact"] for c in r["contacts"] if c["force_max"] > 0}
                <= {"l_foot", "r_foot"}]
    assert standing, "the car egress plan stops on its feet alone"
    for record in standing:
        q = np.array(record["q"])
        com = pin.centerOfMass(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        corners = np.array([data.oMf[model.getFrameId(c["frame"])].translation[:2]
                            for c in record["contacts"] if c["force_max"] > 0])
        assert _inside_by(com[:2], corners) > 0.01, record["id"]


def _limb_objective(model: pin.Model, frame: str, q_body: np.ndarray, target: np.ndarray,
                    rotation: np.ndarray, orientation_weight: float = 1.0):
    """The limb joints' bounds and the squared distance of `frame` to (target, rotation),
    position [m] and orientation [rad] weighed alike (the QP's foot tasks), built here from
    the URDF alone."""
    data = model.createData()
    fid = model.getFrameId(frame)
    chain = [j for j in model.supports[model.frames[fid].parentJoint] if j > 1]
    rows = [model.joints[j].idx_q for j in chain]

    def cost(x: np.ndarray) -> float:
        q = q_body.copy()
        q[rows] = x
        pin.framesForwardKinematics(model, data, q)
        place = data.oMf[fid]
        return float(np.sum((place.translation - target) ** 2) + orientation_weight
                     * np.sum(pin.log3(place.rotation @ rotation.T) ** 2))

    def miss(x: np.ndarray) -> float:
        q = q_body.copy()
        q[rows] = x
        pin.framesForwardKinematics(model, data, q)
        return float(np.linalg.norm(data.oMf[fid].translation - target))

    bounds = list(zip(model.lowerPositionLimit[rows], model.upperPositionLimit[rows],
                      strict=True))
    return rows, bounds, cost, miss


def test_the_seated_swing_is_out_of_the_legs_reach_and_the_left_swing_is_not(
        loaded: LoadedTask, plan: dict) -> None:
    """The plan says the seated right leg cannot follow its swing's arc (its hip roll at the
    limit: on the emulator that foot lands 6-9 cm short) and the left one can. Checked with
    another optimizer (L-BFGS-B on the URDF, several starts) at the arc points."""
    from scipy.optimize import minimize

    from contactplan.control.motions import slerp, swing_path
    from contactplan.spec.task import SwingMotion

    model, data = urdf_model(plan)
    by_id = {c["id"]: c for phase in plan["phases"] for c in phase["candidates"]}
    transitions = {t["from"]: t for t in plan["transitions"]}
    specs = {t.from_: t for t in loaded.task.transitions}

    def unit(q: list[float]) -> np.ndarray:
        out = np.array(q, dtype=float)
        out[3:7] /= np.linalg.norm(out[3:7])
        return out

    def best_miss(source: str, s: float, weight: float = 1.0) -> float:
        k = [phase["name"] for phase in plan["phases"]].index(source)
        entry, check = transitions[source], transitions[source]["swing_checks"][0]
        motion = next(m for m in specs[source].motions if isinstance(m, SwingMotion))
        support = entry["support_pose"]
        q_start = unit(support["q"] if support and support["feasible"]
                       else by_id[plan["sequence"][k]]["q"])
        q_end = unit(by_id[plan["sequence"][k + 1]]["q"])
        fid = model.getFrameId(check["frame"])
        ends = []
        for q in (q_start, q_end):
            pin.framesForwardKinematics(model, data, q)
            ends.append(data.oMf[fid].copy())
        up = np.array([0.0, 0.0, 1.0])  # floor pan and platform tops
        target, _ = swing_path(ends[0].translation, ends[1].translation, up, up, motion.lift,
                               motion.clearance, s, 1.0)
        rotation = slerp(ends[0].rotation, ends[1].rotation, s, 1.0)
        rows, bounds, cost, miss = _limb_objective(model, check["frame"], q_start, target,
                                                   rotation, weight)
        found = [minimize(cost, np.clip(x0, *np.transpose(bounds)), method="L-BFGS-B",
                          bounds=bounds) for x0 in (q_start[rows], q_end[rows],
                                                    0.5 * (q_start[rows] + q_end[rows]))]
        return miss(min(found, key=lambda r: r.fun).x)

    seated = transitions["sit"]["swing_checks"][0]
    assert seated["swing"] == "r_foot" and seated["reach_error"] > 0.05
    assert "r_leg_hpx" in seated["joints_at_limit"]
    assert abs(best_miss("sit", seated["at"]) - seated["reach_error"]) < 0.005
    # a swing that lets the sole turn on the way (`orientation_weight`) stays on its arc
    from contactplan.plan.evaluate import Context, build_problem
    from contactplan.plan.planner import all_candidates
    from contactplan.plan.swings import swing_reach

    ctx = Context.from_task(loaded)
    descriptors = {f"{loaded.task.phases[d.phase].name}/{d.index}": d
                   for d in all_candidates(loaded, ctx)}
    motion = next(m for m in specs["sit"].motions if isinstance(m, SwingMotion))
    support = transitions["sit"]["support_pose"]
    start = support["q"] if support and support["feasible"] else by_id[plan["sequence"][0]]["q"]
    contact = {}
    for k in (0, 1):
        problem = build_problem(ctx, descriptors[plan["sequence"][k]], {})
        contact[k] = next((c for c in problem.contacts if c.name == "r_foot"), None)
    turned = swing_reach(ctx.robot, motion.model_copy(update={"orientation_weight": 0.01}),
                         contact[0], contact[1], unit(start),
                         unit(by_id[plan["sequence"][1]]["q"]))
    assert turned.error < 0.01
    assert best_miss("sit", turned.at, 0.01) < 0.01
    left = transitions["move_right_inside"]["swing_checks"][0]
    assert left["swing"] == "l_foot" and left["reach_error"] < 0.01
    for s in np.linspace(0.1, 1.0, 10):
        assert best_miss("move_right_inside", float(s)) < 0.01
