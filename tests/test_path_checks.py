"""Lazy collision checks of the moves in the pose-sequence search (plan/paths.py)."""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import numpy as np
import pytest

from contactplan.model.collision_spheres import (
    resting_bodies,
    robot_spheres,
    sphere_positions,
    spheres_near_frame,
    touching_bodies,
)
from contactplan.model.robot import RobotModel
from contactplan.plan.graph import NodeData, best_sequence, pose_layers
from contactplan.plan.paths import lazy_best_sequence
from contactplan.spec.project import load_task

TASK = Path(__file__).resolve().parents[1] / "tasks" / "car_egress.yaml"


class TablePenalty:
    """A checker whose move penalties come from a hidden table; counts what it is asked."""

    def __init__(self, table: dict[tuple[str, str], float]) -> None:
        self.table = table
        self.asked: list[tuple[str, str]] = []

    def penalty(self, a: dict, b: dict) -> float:
        self.asked.append((a["id"], b["id"]))
        return self.table[(a["id"], b["id"])]


def _random_problem(rng: np.random.Generator, sizes: list[int]):
    layers = [[{"id": f"{k}/{i}", "cost": float(rng.uniform(0, 5))} for i in range(n)]
              for k, n in enumerate(sizes)]
    edges = [rng.uniform(0, 3, (len(a), len(b))) for a, b in zip(layers, layers[1:],
                                                                strict=False)]
    # about a third of the moves collide, some badly
    table = {(a["id"], b["id"]): float(rng.choice([0.0, 0.0, rng.uniform(0, 20)]))
             for k in range(len(edges)) for a in layers[k] for b in layers[k + 1]}
    return layers, edges, table


def _oracle(layers, edges, table) -> float:
    """Shortest path through the fully penalised layered graph, by networkx."""
    g = nx.DiGraph()
    for node in layers[0]:
        g.add_edge("start", node["id"], weight=0.0)
    for k, m in enumerate(edges):
        for i, a in enumerate(layers[k]):
            for j, b in enumerate(layers[k + 1]):
                g.add_edge(a["id"], b["id"], weight=a["cost"] + m[i, j]
                           + table[(a["id"], b["id"])])
    for node in layers[-1]:
        g.add_edge(node["id"], "end", weight=node["cost"])
    return nx.shortest_path_length(g, "start", "end", weight="weight")


def test_the_lazy_search_finds_the_optimum_of_the_fully_penalised_graph() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        sizes = [int(rng.integers(1, 4))] + [int(rng.integers(3, 9)) for _ in range(4)]
        layers, edges, table = _random_problem(rng, sizes)
        checker = TablePenalty(table)
        index = [{n["id"]: i for i, n in enumerate(layer)} for layer in layers]

        def search(penalties, layers=layers, edges=edges, index=index):
            m = [e.copy() for e in edges]
            for (k, i, j), extra in penalties.items():
                m[k][i, j] += extra
            costs = pose_layers([[NodeData(n["id"], n["cost"]) for n in layer]
                                 for layer in layers], m)
            sequence, total = best_sequence(costs)
            return [(k, index[k][n]) for k, n in enumerate(sequence)], total

        total, searches = lazy_best_sequence(search, layers, checker)
        assert np.isclose(total, _oracle(layers, edges, table))
        assert searches >= 1
        assert len(set(checker.asked)) == len(checker.asked)  # each move checked once
        assert len(checker.asked) < len(table)  # and far from all of them


def test_only_the_body_around_a_point_contact_may_touch_its_surface() -> None:
    loaded = load_task(TASK)
    robot = RobotModel(loaded.urdf_path, loaded.robot)
    spheres = robot_spheres(robot)
    near = spheres_near_frame(robot, spheres, robot.frame_of("chest"), 0.06)
    on_torso = np.array([link == "utorso" for link in spheres.link])
    assert near.any() and np.all(on_torso[near])  # the chest plate's spheres only
    assert near.sum() < 0.2 * on_torso.sum()  # not the torso's edges
    # the criterion, recomputed: sphere surface within reach of the chest at the neutral pose
    robot.update(robot.neutral())
    chest = robot.position(robot.frame_of("chest"))
    gap = np.linalg.norm(sphere_positions(robot, spheres) - chest, axis=1) - spheres.radius
    assert np.array_equal(near, gap < 0.06)


def test_the_rest_of_a_point_contacts_link_may_rest_on_its_body() -> None:
    """Around the chest point the torso may touch the bar at any depth; the rest of the torso
    may only rest on it (no margin, no sinking), like its neighbours; the limbs may do
    neither; a planar contact's whole link touches its surface."""
    loaded = load_task(TASK)
    robot = RobotModel(loaded.urdf_path, loaded.robot)
    spheres = robot_spheres(robot)
    contacts = [("chest", "point", "dash_bar"), ("l_foot_sole", "planar", "floor_pan")]
    touching = touching_bodies(robot, spheres, contacts)
    resting = resting_bodies(robot, spheres, contacts)
    near = spheres_near_frame(robot, spheres, robot.frame_of("chest"), 0.06)
    for k, link in enumerate(spheres.link):
        assert ("dash_bar" in touching[k]) == bool(near[k])  # touching: around the point only
        if link == "utorso":
            assert ("dash_bar" in resting[k]) == (not near[k])
        elif link == "l_foot":
            assert touching[k] == {"floor_pan"} and not resting[k]
        elif link.startswith(("l_", "r_")) and not link.endswith("scap"):  # limbs: neither
            assert "dash_bar" not in resting[k]


def test_a_support_pose_on_the_edge_of_its_feet_costs_the_penalty() -> None:
    """Node cost in the pose graph: the pose cost, plus EDGE_SUPPORT_PENALTY for a candidate
    whose support pose lost its force margin, so that any connected alternative wins."""
    from contactplan.plan.planner import EDGE_SUPPORT_PENALTY, graph_pose_cost

    assert graph_pose_cost({"pose_cost": 2.0, "support_margin": True}) == 2.0
    assert graph_pose_cost({"pose_cost": 2.0}) == 2.0  # its transition lifts nothing
    edge = graph_pose_cost({"pose_cost": 2.0, "support_margin": False})
    assert edge == 2.0 + EDGE_SUPPORT_PENALTY
    # cheaper by pose cost, dearer in the graph than a margin-keeping pose 100x its cost
    layers = [[NodeData("a/edge", graph_pose_cost({"pose_cost": 1.0, "support_margin": False})),
               NodeData("a/held", graph_pose_cost({"pose_cost": 100.0, "support_margin": True}))],
              [NodeData("b/0", 0.0)]]
    costs = pose_layers(layers, [np.zeros((2, 1))])
    sequence, _ = best_sequence(costs)
    assert [str(n) for n in sequence] == ["a/held", "b/0"]


def test_prefetched_clearances_are_the_serial_ones_to_the_bit() -> None:
    """The pool measures every sample of the moves of a search apart (`prefetch`); folded,
    they give what `clearance` measures in one process, staged moves (through a support
    pose) and direct ones alike. Nominal poses stand in for solved ones (the checker only
    reads ids and configurations)."""
    from contactplan.plan.candidates import nominal_configurations, phase_candidates
    from contactplan.plan.evaluate import Context
    from contactplan.plan.paths import PathChecker
    from contactplan.plan.planner import _pool

    loaded = load_task(TASK)
    ctx = Context.from_task(loaded)
    nominals = nominal_configurations(loaded, ctx.robot)
    phases = loaded.task.phases
    layers = [phase_candidates(loaded, ctx.env, k, nominals[k])[:3] for k in (1, 2)]
    by_id = {f"{phases[d.phase].name}/{d.index}": d for layer in layers for d in layer}
    rng = np.random.default_rng(3)  # the nominal poses of a phase are one: spread them

    def spread(q: tuple[float, ...]) -> list[float]:
        out = np.array(q)
        out[7:] += rng.uniform(-0.4, 0.4, len(out) - 7)
        return out.tolist()

    records = [[{"id": f"{phases[d.phase].name}/{d.index}", "q": spread(d.q_nominal)}
                for d in layer] for layer in layers]
    a0 = records[0][0]["id"]  # one staged start: its "support pose" is another nominal pose
    supports = {a0: {"feasible": True, "q": records[1][2]["q"]}}
    moves = [(a, b) for a in records[0] for b in records[1]]
    serial = PathChecker(ctx, by_id, supports)
    expected = {(a["id"], b["id"]): serial.clearance(a, b) for a, b in moves}
    pool = _pool(ctx, 2)
    try:
        parallel = PathChecker(ctx, by_id, supports, pool=pool, workers=2)
        parallel.prefetch(moves[:4])  # two searches' worth: the cached ones are not redone
        parallel.prefetch(moves)
    finally:
        pool.shutdown()
    assert parallel.clearances == expected
    assert len(set(expected.values())) > len(moves) // 2  # the moves differ
    assert min(found.any for found, _ in expected.values()) < 0.0  # some collide


SEATED_SAMPLES = 8  # landings of the seated foot-out; with its default weights the search
# picks one the leg does not reach best


def _seated_task(tmp_path: Path, weight: float) -> Path:
    """The seated foot-out test task with `connectivity.swing_reach_weight` set."""
    import yaml

    source = Path(__file__).parent / "data" / "seated_foot_out.yaml"
    document = yaml.safe_load(source.read_text())
    for key in ("robot", "environment"):
        document[key] = str((source.parent / document[key]).resolve())
    document.setdefault("connectivity", {})["swing_reach_weight"] = weight
    for contact in document["phases"][1]["contacts"]:
        if contact.get("region"):
            contact["region"]["samples"] = SEATED_SAMPLES
    path = tmp_path / f"seated_{weight:g}.yaml"
    path.write_text(yaml.safe_dump(document, sort_keys=False))
    return path


def test_a_swing_reach_weight_picks_the_landing_the_leg_reaches(tmp_path: Path) -> None:
    """With a dominant `swing_reach_weight` the sequence search lands the seated right foot
    on the candidate whose swing the leg follows best: the brute-force minimum of the swing
    check over every usable landing (each checked from the seated pose's support pose)."""
    from contactplan.plan.evaluate import Context, build_problem
    from contactplan.plan.planner import all_candidates, plan_task
    from contactplan.plan.swings import swing_reach, unit_quaternion
    from contactplan.spec.task import SwingMotion

    plan, _ = plan_task(load_task(_seated_task(tmp_path, 1e9)), workers=1)
    loaded = load_task(_seated_task(tmp_path, 0.0))
    ctx = Context.from_task(loaded)
    by_id = {f"{loaded.task.phases[d.phase].name}/{d.index}": d
             for d in all_candidates(loaded, ctx)}
    motion = next(m for m in loaded.task.transitions[0].motions if isinstance(m, SwingMotion))
    sit = plan["phases"][0]["candidates"][0]
    support = plan["transitions"][0]["support_pose"]
    start = support["q"] if support and support["feasible"] else sit["q"]
    here = build_problem(ctx, by_id[sit["id"]], {})
    begin = next(c for c in here.contacts if c.name == motion.swing)
    misses = {}
    for record in plan["phases"][1]["candidates"]:
        if not record["feasible"]:
            continue
        end = next(c for c in build_problem(ctx, by_id[record["id"]], {}).contacts
                   if c.name == motion.swing)
        misses[record["id"]] = swing_reach(ctx.robot, motion, begin, end, unit_quaternion(start),
                                           unit_quaternion(record["q"])).error
    assert len(misses) >= 2 and max(misses.values()) - min(misses.values()) > 1e-3
    chosen = plan["sequence"][1]
    assert misses[chosen] == min(misses.values())
    assert plan["transitions"][0]["swing_checks"][0]["reach_error"] == \
        pytest.approx(misses[chosen], abs=1e-9)
