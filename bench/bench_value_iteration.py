"""Micro-benchmark: value iteration on 6 layers x 1000 poses vs networkx Dijkstra.

Run ``python bench/bench_value_iteration.py [--layers 6] [--nodes 1000]``. Reports the
time of each step (connectivity costs, graph build, matrix extraction, sweeps), the
planner's own path (``pose_layers``: the cost arrays without a networkx graph, then the same
value iteration), and the baseline, networkx ``single_source_dijkstra`` on the same graph
with a super source and sink and node costs folded into the edge weight; checks all three
find the same path and cost. The target is value iteration <= 1 s. Timings are reported,
not asserted.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from contactplan.plan.graph import (
    NodeData,
    best_sequence,
    build_pose_graph,
    connectivity_costs,
    layer_costs,
    pose_layers,
    value_iteration,
)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layers", type=int, default=6)
    parser.add_argument("--nodes", type=int, default=1000)
    parser.add_argument("--points", type=int, default=8, help="contact points per pose")
    parser.add_argument("--joints", type=int, default=30)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    n, n_layers = args.nodes, args.layers

    points = [rng.normal(size=(n, args.points, 3)) for _ in range(n_layers)]
    joints = [rng.normal(size=(n, args.joints)) for _ in range(n_layers)]
    layers = [
        [NodeData(f"phase{k}/{i}", float(c)) for i, c in enumerate(rng.uniform(0, 10, n))]
        for k in range(n_layers)
    ]

    t0 = time.perf_counter()
    matrices = [
        connectivity_costs(points[k], points[k + 1], joints[k], joints[k + 1], 1.0e4, 1.0e1)
        for k in range(n_layers - 1)
    ]
    t_conn = time.perf_counter() - t0

    t0 = time.perf_counter()
    graph = build_pose_graph(layers, matrices)
    t_build = time.perf_counter() - t0

    t0 = time.perf_counter()
    costs = layer_costs(graph)
    t_extract = time.perf_counter() - t0
    t0 = time.perf_counter()
    _, _, sweeps = value_iteration(costs)
    t_sweeps = time.perf_counter() - t0

    t0 = time.perf_counter()
    path, total = best_sequence(graph)
    t_ours = time.perf_counter() - t0

    # what the planner runs: the cost arrays straight from the matrices, no networkx graph
    t0 = time.perf_counter()
    arrays = pose_layers(layers, matrices)
    t_arrays = time.perf_counter() - t0
    t0 = time.perf_counter()
    path_arrays, total_arrays = best_sequence(arrays)
    t_planner = time.perf_counter() - t0

    import networkx as nx

    pose = {node: d["pose_cost"] for node, d in graph.nodes(data=True)}
    pose["__sink__"] = 0.0
    graph.add_edges_from(("__source__", node.id, {"cost": 0.0}) for node in layers[0])
    graph.add_edges_from((node.id, "__sink__", {"cost": 0.0}) for node in layers[-1])
    t0 = time.perf_counter()
    length, base_path = nx.single_source_dijkstra(
        graph, "__source__", "__sink__", weight=lambda u, v, d: d["cost"] + pose[v]
    )
    t_dijkstra = time.perf_counter() - t0

    edges = sum(m.size for m in matrices)
    print(f"graph: {n_layers} layers x {n} nodes, {edges} edges")
    print(f"connectivity_costs (all layer pairs): {t_conn * 1e3:8.1f} ms")
    print(f"build_pose_graph (networkx):         {t_build * 1e3:8.1f} ms")
    print(f"layer_costs (extract matrices once): {t_extract * 1e3:8.1f} ms")
    print(f"value_iteration sweeps ({sweeps} sweeps):    {t_sweeps * 1e3:8.1f} ms")
    print(f"best_sequence from the graph:        {t_ours * 1e3:8.1f} ms  (target <= 1000 ms)")
    print(f"pose_layers (arrays, no graph):      {t_arrays * 1e3:8.1f} ms")
    print(f"best_sequence from the arrays:       {t_planner * 1e3:8.1f} ms  (the planner's path)")
    print(f"planner total (pose_layers + VI):    {(t_arrays + t_planner) * 1e3:8.1f} ms")
    print(f"networkx dijkstra baseline:          {t_dijkstra * 1e3:8.1f} ms")
    print(f"ratio dijkstra / best_sequence:      {t_dijkstra / t_ours:8.1f}x")
    same = base_path[1:-1] == path and abs(length - total) <= 1e-9 * max(1.0, abs(total))
    same &= path_arrays == path and total_arrays == total
    print(f"same path and cost as dijkstra:      {same} (cost {total:.6f})")
    if not same:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
