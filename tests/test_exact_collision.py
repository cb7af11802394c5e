"""Exact primitive-to-body distances (coal): checked against PyBullet's closest points, and
shown to see the box corners the planner's sphere cover misses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pybullet as p
import pytest
import yaml

from contactplan.emulator.world import RobotBody, build_environment
from contactplan.model.collision_spheres import robot_spheres, sphere_positions
from contactplan.model.environment import Environment
from contactplan.model.exact_collision import ExactCollision
from contactplan.model.robot import RobotModel
from contactplan.spec.environment import EnvironmentSpec
from contactplan.spec.robot import RobotSpec

ROOT = Path(__file__).resolve().parents[1]
URDF = ROOT / "robots" / "atlas" / "atlas.urdf"
CAR = ROOT / "environments" / "polaris_ranger.yaml"


def _robot() -> RobotModel:
    spec = RobotSpec.model_validate(yaml.safe_load((URDF.parent / "robot.yaml").read_text()))
    return RobotModel(URDF, spec)


def _random_poses(robot: RobotModel, count: int, seed: int) -> list[np.ndarray]:
    """Crouched-ish random poses with the pelvis in the car's cab, most of them overlapping
    the seat, the dashboard or the roll cage somewhere."""
    rng = np.random.default_rng(seed)
    poses = []
    for _ in range(count):
        q = robot.neutral()
        q[:3] = [rng.uniform(-0.05, 0.3), rng.uniform(-0.5, 0.1), rng.uniform(0.95, 1.25)]
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0.0, 0.6)
        q[3:6], q[6] = np.sin(angle / 2) * axis, np.cos(angle / 2)
        low, high = robot.q_min, robot.q_max
        q[7:] = low + (high - low) * rng.uniform(0.2, 0.8, size=low.size)
        poses.append(q)
    return poses


def test_distances_match_pybullet_closest_points() -> None:
    """Every (link, body) pair within 3 cm: coal's signed distance equals PyBullet's closest
    point distance (an independent implementation) to 2 mm, penetrations included."""
    robot = _robot()
    env_spec = EnvironmentSpec.model_validate(yaml.safe_load(CAR.read_text()))
    exact = ExactCollision(robot, Environment.from_spec(env_spec))
    cid = p.connect(p.DIRECT)
    try:
        bodies = build_environment(cid, env_spec)
        body = RobotBody.load(cid, URDF)
        link_name = {index: name for name, index in body.link_index.items()}
        compared = penetrating = 0
        for q in _random_poses(robot, 12, seed=3):
            robot.update(q)
            body.place(q)
            ours: dict[tuple[str, str], float] = {}
            for distance, link, name in exact.pair_distances(reach=0.05):
                ours[(link, name)] = min(distance, ours.get((link, name), np.inf))
            theirs: dict[tuple[str, str], float] = {}
            for bid, name in bodies.items():
                for point in p.getClosestPoints(body.body, bid, 0.05, physicsClientId=cid):
                    key = (link_name[point[3]], name)
                    theirs[key] = min(point[8], theirs.get(key, np.inf))
            for key in set(ours) | set(theirs):
                a, b = ours.get(key, np.inf), theirs.get(key, np.inf)
                if min(a, b) < 0.03:
                    assert a == pytest.approx(b, abs=2e-3), key
                    compared += 1
                    penetrating += min(a, b) < -0.005
        assert compared > 50 and penetrating > 10  # the poses do test overlaps
    finally:
        p.disconnect(cid)


def test_a_box_corner_the_sphere_cover_misses_is_seen() -> None:
    """A 2 cm ball centred on a top corner of the torso box overlaps it by its radius; the
    spheres covering the box from the inside leave that corner out, and say it is clear."""
    robot = _robot()
    q = robot.neutral()
    q[2] = 1.0
    robot.update(q)
    probe = ExactCollision(robot, Environment.from_spec(EnvironmentSpec(name="none", bodies=[])))
    probe.pair_distances()  # places the primitives
    torso = [i for i, link in enumerate(probe.links) if link == "utorso"]
    boxes = [i for i in torso if type(probe.shapes[i]).__name__ == "Box"]
    assert boxes
    i = boxes[0]
    placement = probe.geometry_data.oMg[i]
    corner = placement.act(np.asarray(probe.shapes[i].halfSide) * np.array([1.0, 1.0, 1.0]))
    ball = EnvironmentSpec.model_validate({"name": "ball", "bodies": [
        {"name": "ball", "shape": "sphere", "radius": 0.02, "position": corner.tolist(),
         "obstacle": True}]})
    env = Environment.from_spec(ball)
    exact = ExactCollision(robot, env).clearances()
    assert exact[1].body == "ball" and exact[1].distance == pytest.approx(-0.02, abs=1e-3)
    spheres = robot_spheres(robot)
    found = env.nearest(sphere_positions(robot, spheres), spheres.radius)
    assert float(np.min(found.distance)) > 0.01  # the cover says: clear by more than 1 cm


def test_nearest_first_search_finds_the_brute_force_minima() -> None:
    """`clearances` stops early on bounding-sphere lower bounds; its two minima are those of
    measuring every pair."""
    robot = _robot()
    env = Environment.from_spec(EnvironmentSpec.model_validate(yaml.safe_load(CAR.read_text())))
    exact = ExactCollision(robot, env)
    for q in _random_poses(robot, 20, seed=5):
        robot.update(q)
        pairs = exact.pair_distances()
        nearest, obstacle = exact.clearances()
        assert nearest.distance == min(d for d, _, _ in pairs)
        assert obstacle.distance == min((d for d, _, b in pairs if b in exact.obstacles),
                                        default=0.25)
