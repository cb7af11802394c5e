"""Pose graph + value iteration, checked against networkx shortest paths and a loop oracle."""

from __future__ import annotations

import networkx as nx
import numpy as np
import pytest

from contactplan.plan.graph import (
    InfeasibleSequenceError,
    NodeData,
    best_sequence,
    build_pose_graph,
    connectivity_costs,
    layer_costs,
    pose_layers,
    value_iteration,
)

SOURCE, SINK = "__source__", "__sink__"


def random_layers(
    rng: np.random.Generator, n_layers: int
) -> tuple[list[list[NodeData]], list[np.ndarray]]:
    sizes = [int(rng.choice([1, 1, 2, 3, 5, 8])) for _ in range(n_layers)]
    layers = [
        [NodeData(f"p{k}/{i}", float(rng.uniform(0.0, 10.0))) for i in range(size)]
        for k, size in enumerate(sizes)
    ]
    matrices = [rng.uniform(0.0, 20.0, (sizes[k], sizes[k + 1])) for k in range(n_layers - 1)]
    return layers, matrices


def dijkstra_oracle(graph: nx.DiGraph) -> tuple[list[str], float]:
    """Fold node costs into edge weights and add a super source and sink; then Dijkstra."""
    folded = nx.DiGraph()
    n_layers = 1 + max(d["phase"] for _, d in graph.nodes(data=True))
    for node, attrs in graph.nodes(data=True):
        if attrs["phase"] == 0:
            folded.add_edge(SOURCE, node, w=attrs["pose_cost"])
        if attrs["phase"] == n_layers - 1:
            folded.add_edge(node, SINK, w=0.0)
    for u, v, attrs in graph.edges(data=True):
        folded.add_edge(u, v, w=attrs["cost"] + graph.nodes[v]["pose_cost"])
    length, path = nx.single_source_dijkstra(folded, SOURCE, SINK, weight="w")
    return path[1:-1], length


def path_cost(graph: nx.DiGraph, path: list[str]) -> float:
    nodes = sum(graph.nodes[n]["pose_cost"] for n in path)
    return nodes + sum(graph.edges[u, v]["cost"] for u, v in zip(path, path[1:], strict=False))


@pytest.mark.parametrize("seed", range(40))
def test_matches_dijkstra_on_random_layered_graphs(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n_layers = int(rng.integers(1, 8))
    layers, matrices = random_layers(rng, n_layers)
    if seed % 3 == 0 and n_layers > 1:  # remove some edges, keeping at least one per row
        for m in matrices:
            drop = rng.random(m.shape) < 0.4
            drop[np.arange(m.shape[0]), rng.integers(0, m.shape[1], m.shape[0])] = False
            m[drop] = np.inf
    graph = build_pose_graph(layers, matrices)
    path, total = best_sequence(graph)
    oracle_path, oracle_total = dijkstra_oracle(graph)
    assert path == oracle_path
    assert total == pytest.approx(oracle_total, rel=1e-12, abs=1e-12)
    assert total == pytest.approx(path_cost(graph, path), rel=1e-12)
    assert [graph.nodes[n]["phase"] for n in path] == list(range(n_layers))
    _, _, sweeps = value_iteration(graph)
    assert sweeps <= n_layers


def test_values_are_costs_to_go_for_every_node() -> None:
    rng = np.random.default_rng(99)
    layers, matrices = random_layers(rng, 5)
    graph = build_pose_graph(layers, matrices)
    values, successor, _ = value_iteration(graph)
    reverse = graph.reverse(copy=True)
    last = [n.id for n in layers[-1]]
    for node in last:
        reverse.add_edge(SINK, node, cost=0.0)
    # Cost-to-go of u = C_p(u) + min over paths of sum(edge + C_p(next)); on the reversed graph
    # with weights edge + C_p(tail in forward graph), a single Dijkstra from the sink gives it.
    weights = {
        (u, v): d["cost"] + (graph.nodes[u]["pose_cost"] if u != SINK else 0.0)
        for u, v, d in reverse.edges(data=True)
    }
    nx.set_edge_attributes(reverse, weights, "w")
    to_go = nx.single_source_dijkstra_path_length(reverse, SINK, weight="w")
    for node in graph.nodes:
        assert values[node] == pytest.approx(to_go[node] + graph.nodes[node]["pose_cost"])
        nxt = successor[node]
        if graph.nodes[node]["phase"] == len(layers) - 1:
            assert nxt is None
        else:
            assert values[node] == pytest.approx(
                graph.nodes[node]["pose_cost"] + graph.edges[node, nxt]["cost"] + values[nxt]
            )


def test_sweeps_equal_layer_count_when_values_must_propagate() -> None:
    layers = [[NodeData((k, i), 1.0) for i in range(3)] for k in range(6)]
    matrices = [np.arange(9.0).reshape(3, 3) + k for k in range(5)]
    _, _, sweeps = value_iteration(build_pose_graph(layers, matrices))
    assert sweeps == 6


def test_callable_and_precomputed_connectivity_agree() -> None:
    rng = np.random.default_rng(5)
    layers = [
        [NodeData(f"{k}/{i}", float(rng.uniform()), rng.normal(size=3)) for i in range(4)]
        for k in range(3)
    ]

    def cost(a: list[NodeData], b: list[NodeData]) -> np.ndarray:
        return np.array([[float(np.sum((x.data - y.data) ** 2)) for y in b] for x in a])

    matrices = [cost(layers[k], layers[k + 1]) for k in range(2)]
    g1 = build_pose_graph(layers, cost)
    g2 = build_pose_graph(layers, matrices)
    assert nx.utils.graphs_equal(g1, g2)
    assert best_sequence(g1) == best_sequence(g2)
    np.testing.assert_array_equal(layer_costs(g1).edge_costs[1], matrices[1])


def test_graph_structure_and_attributes() -> None:
    layers = [[NodeData("a", 1.0, {"q": 1})], [NodeData("b", 2.0), NodeData("c", 3.0)]]
    graph = build_pose_graph(layers, [np.array([[4.0, np.inf]])])
    assert graph.nodes["a"] == {"phase": 0, "index": 0, "pose_cost": 1.0, "data": {"q": 1}}
    assert graph.nodes["c"]["phase"] == 1 and graph.nodes["c"]["index"] == 1
    assert list(graph.edges(data=True)) == [("a", "b", {"cost": 4.0})]
    assert best_sequence(graph) == (["a", "b"], 7.0)


def test_single_layer_picks_cheapest_pose() -> None:
    graph = build_pose_graph([[NodeData("x", 3.0), NodeData("y", 1.5)]], [])
    assert best_sequence(graph) == (["y"], 1.5)


def test_disconnected_layers_are_infeasible() -> None:
    layers = [[NodeData("a", 0.0)], [NodeData("b", 0.0)], [NodeData("c", 0.0)]]
    graph = build_pose_graph(layers, [np.array([[1.0]]), np.array([[np.inf]])])
    values, successor, _ = value_iteration(graph)
    assert values["a"] == np.inf and successor["a"] is None and successor["b"] is None
    with pytest.raises(InfeasibleSequenceError):
        best_sequence(graph)


@pytest.mark.parametrize("empty", [0, 1, 2])
def test_an_empty_phase_is_infeasible(empty: int) -> None:
    layers = [[NodeData(f"{k}/0", 1.0)] for k in range(3)]
    layers[empty] = []
    matrices = [np.zeros((len(layers[k]), len(layers[k + 1]))) for k in range(2)]
    graph = build_pose_graph(layers, matrices)
    with pytest.raises(InfeasibleSequenceError, match=str(empty)):
        best_sequence(graph)


def test_rejects_malformed_input() -> None:
    a, b = NodeData("a", 0.0), NodeData("b", 0.0)
    with pytest.raises(ValueError, match="duplicate"):
        build_pose_graph([[a], [NodeData("a", 1.0)]], [np.zeros((1, 1))])
    with pytest.raises(ValueError, match="non-finite"):
        build_pose_graph([[NodeData("a", np.nan)]], [])
    with pytest.raises(ValueError, match="shape"):
        build_pose_graph([[a], [b]], [np.zeros((2, 1))])
    with pytest.raises(ValueError, match="NaN"):
        build_pose_graph([[a], [b]], [np.array([[np.nan]])])
    with pytest.raises(ValueError, match="matrices"):
        build_pose_graph([[a], [b]], [])
    graph = build_pose_graph([[a], [b], [NodeData("c", 0.0)]], [np.zeros((1, 1))] * 2)
    graph.add_edge("a", "c", cost=1.0)  # skips a layer
    with pytest.raises(ValueError, match="layer"):
        value_iteration(graph)


def test_connectivity_costs_match_loop_oracle() -> None:
    rng = np.random.default_rng(3)
    pa, pb = rng.normal(size=(4, 5, 3)), rng.normal(size=(6, 5, 3))
    ja, jb = rng.normal(size=(4, 28)), rng.normal(size=(6, 28))
    w1, w2 = 1.0e4, 1.0e1
    got = connectivity_costs(pa, pb, ja, jb, w1, w2)
    assert got.shape == (4, 6)
    for i in range(4):
        for j in range(6):
            points = sum(np.linalg.norm(pa[i, p] - pb[j, p]) ** 2 for p in range(5))
            joints = np.linalg.norm(ja[i] - jb[j]) ** 2
            assert got[i, j] == pytest.approx(w1 * points + w2 * joints, rel=1e-12)


def test_connectivity_costs_resolve_nearby_poses() -> None:
    # The |a|^2+|b|^2-2ab expansion would return ~1e-12 noise here instead of 1e-16.
    base = np.full((1, 3, 3), 100.0)
    near = base + 1e-8
    got = connectivity_costs(base, near, np.zeros((1, 2)), np.zeros((1, 2)), 1.0, 1.0)
    assert got[0, 0] == pytest.approx(9e-16, rel=1e-6)
    same = connectivity_costs(base, base, np.ones((1, 2)), np.ones((1, 2)), 1.0, 1.0)
    assert same[0, 0] == 0.0


def test_connectivity_costs_validate_shapes() -> None:
    with pytest.raises(ValueError):
        connectivity_costs(
            np.zeros((2, 3, 3)), np.zeros((2, 4, 3)), np.zeros((2, 1)), np.zeros((2, 1)), 1.0, 1.0
        )
    with pytest.raises(ValueError):
        connectivity_costs(
            np.zeros((2, 3, 3)), np.zeros((2, 3, 3)), np.zeros((3, 1)), np.zeros((2, 1)), 1.0, 1.0
        )


def networkx_oracle(layers: list[list[NodeData]], matrices: list[np.ndarray]) -> nx.DiGraph:
    """The pose graph built edge by edge through networkx's public API."""
    graph = nx.DiGraph(n_layers=len(layers))
    for k, layer in enumerate(layers):
        for i, node in enumerate(layer):
            graph.add_node(node.id, phase=k, index=i, pose_cost=node.pose_cost, data=node.data)
    for k, m in enumerate(matrices):
        for i, u in enumerate(layers[k]):
            for j, v in enumerate(layers[k + 1]):
                if np.isfinite(m[i, j]):
                    graph.add_edge(u.id, v.id, cost=float(m[i, j]))
    return graph


@pytest.mark.parametrize("seed", range(12))
def test_graph_equals_edge_by_edge_networkx_and_pose_layers_equal_its_costs(seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    layers, matrices = random_layers(rng, int(rng.integers(1, 6)))
    for m in matrices:
        m[rng.random(m.shape) < 0.3] = np.inf
    graph = build_pose_graph(layers, matrices)
    oracle = networkx_oracle(layers, matrices)
    assert nx.utils.graphs_equal(graph, oracle)
    assert list(graph.edges(data=True)) == list(oracle.edges(data=True))
    assert {v: dict(p) for v, p in graph.pred.items()} == {
        v: dict(p) for v, p in oracle.pred.items()
    }
    graph.remove_edges_from(list(graph.edges)[:1])  # still a consistent networkx graph
    assert nx.utils.graphs_equal(graph, nx.DiGraph(graph))
    # the planner's path: cost arrays straight from the matrices, same numbers, same answer
    fast = pose_layers(layers, matrices)
    slow = layer_costs(oracle)
    assert fast.ids == slow.ids
    for a, b in zip(fast.pose_costs + fast.edge_costs, slow.pose_costs + slow.edge_costs,
                    strict=True):
        np.testing.assert_array_equal(a, b)
    assert value_iteration(fast) == value_iteration(slow)
    try:
        expected = best_sequence(oracle)
    except InfeasibleSequenceError:
        with pytest.raises(InfeasibleSequenceError):
            best_sequence(fast)
    else:
        assert best_sequence(fast) == expected


def test_pose_layers_checks_like_build_pose_graph() -> None:
    a, b = NodeData("a", 0.0), NodeData("b", 0.0)
    with pytest.raises(ValueError, match="duplicate"):
        pose_layers([[a], [NodeData("a", 1.0)]], [np.zeros((1, 1))])
    with pytest.raises(ValueError, match="NaN"):
        pose_layers([[a], [b]], [np.array([[np.nan]])])
    with pytest.raises(InfeasibleSequenceError, match="1"):
        pose_layers([[a], []], [np.zeros((1, 0))])
