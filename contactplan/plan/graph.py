"""Pose-sequence optimization: a layered pose graph solved by value iteration (paper Eqs. 3-5).

Every phase contributes a layer of candidate poses (nodes, with a pose cost ``C_p``); edges go
from each pose of phase k to each pose of phase k+1 and carry the connectivity cost ``C_c``
(Eq. 3). The best behaviour is the path through all layers with the least total cost.

The graph is a plain :class:`networkx.DiGraph` so that it can be inspected, drawn or
cross-checked with any networkx algorithm. Value iteration (Eq. 4) does not walk it node by
node: the per-layer cost matrices are extracted once and every sweep updates all nodes
together (Jacobi), as the paper does to exploit parallelism. On a layered graph of L layers
this converges after at most L sweeps; the successor of each node is Eq. 5's argmin.

Conventions: node attributes ``phase`` (layer index), ``index`` (position in the layer),
``pose_cost`` and ``data`` (whatever the caller attached); edge attribute ``cost``. An
infinite connectivity cost means "not connected" and creates no edge.
"""

from __future__ import annotations

import operator
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.distance import cdist

if TYPE_CHECKING:  # the planner never builds a graph: networkx is imported for inspection only
    import networkx as nx

__all__ = [
    "InfeasibleSequenceError",
    "LayerCosts",
    "NodeData",
    "best_sequence",
    "build_pose_graph",
    "connectivity_costs",
    "layer_costs",
    "pose_layers",
    "value_iteration",
]

FloatArray = NDArray[np.float64]
Connectivity = Callable[[Sequence["NodeData"], Sequence["NodeData"]], FloatArray]


class InfeasibleSequenceError(ValueError):
    """No path crosses every layer (an empty layer, or no finite edges between two layers)."""


@dataclass(frozen=True)
class NodeData:
    """One candidate pose: a unique id (e.g. ``"sit/3"``), its pose cost and a payload."""

    id: Hashable
    pose_cost: float
    data: Any = None


def connectivity_costs(
    points_a: FloatArray,
    points_b: FloatArray,
    joints_a: FloatArray,
    joints_b: FloatArray,
    w1: float,
    w2: float,
) -> FloatArray:
    """Eq. 3 for every pair: ``w1 * sum_i |p_i(q) - p_i(q')|^2 + w2 * |B (q - q')|^2``.

    ``points_*`` are the world positions of the same P body points (the phase's specified
    contact points) in each pose, shape ``(N, P, 3)``; ``joints_*`` are the joint coordinates
    only, shape ``(N, J)``: B drops the floating base, so callers pass ``q[7:]``. Returns
    ``(Na, Nb)``. Uses ``cdist`` rather than the ``|a|^2 + |b|^2 - 2ab`` expansion because
    nearby poses are the interesting ones and the expansion loses them to cancellation.
    """
    pa = np.asarray(points_a, dtype=float)
    pb = np.asarray(points_b, dtype=float)
    ja = np.asarray(joints_a, dtype=float)
    jb = np.asarray(joints_b, dtype=float)
    if pa.ndim != 3 or pb.ndim != 3 or pa.shape[1:] != pb.shape[1:] or pa.shape[2] != 3:
        raise ValueError(f"points must be (N, P, 3) with equal P, got {pa.shape} and {pb.shape}")
    if ja.ndim != 2 or jb.ndim != 2 or ja.shape[1] != jb.shape[1]:
        raise ValueError(f"joints must be (N, J) with equal J, got {ja.shape} and {jb.shape}")
    if ja.shape[0] != pa.shape[0] or jb.shape[0] != pb.shape[0]:
        raise ValueError("points and joints must describe the same number of poses")
    na, nb = pa.shape[0], pb.shape[0]
    cost = np.zeros((na, nb))
    if pa.shape[1] and na and nb:
        cost += w1 * cdist(pa.reshape(na, -1), pb.reshape(nb, -1), "sqeuclidean")
    if ja.shape[1] and na and nb:
        cost += w2 * cdist(ja, jb, "sqeuclidean")
    return cost


def _checked_matrices(
    layers: Sequence[Sequence[NodeData]],
    connectivity: Connectivity | Sequence[FloatArray],
) -> list[FloatArray]:
    """The ``L - 1`` connectivity matrices as float arrays, validated (see build_pose_graph)."""
    seen: set[Hashable] = set()
    for layer in layers:
        for node in layer:
            if node.id in seen:
                raise ValueError(f"duplicate node id {node.id!r}")
            if not np.isfinite(node.pose_cost):
                raise ValueError(f"node {node.id!r} has non-finite pose cost {node.pose_cost}")
            seen.add(node.id)
    if not callable(connectivity) and len(connectivity) != max(len(layers) - 1, 0):
        raise ValueError(
            f"need {max(len(layers) - 1, 0)} connectivity matrices, got {len(connectivity)}"
        )
    matrices = []
    for k in range(len(layers) - 1):
        a, b = layers[k], layers[k + 1]
        raw = connectivity(a, b) if callable(connectivity) else connectivity[k]
        cost = np.asarray(raw, dtype=float)
        if cost.shape != (len(a), len(b)):
            raise ValueError(
                f"connectivity {k}->{k + 1} has shape {cost.shape}, want {(len(a), len(b))}"
            )
        if np.isnan(cost).any() or (cost == -np.inf).any():
            raise ValueError(f"connectivity {k}->{k + 1} contains NaN or -inf")
        matrices.append(cost)
    return matrices


def pose_layers(
    layers: Sequence[Sequence[NodeData]],
    connectivity: Connectivity | Sequence[FloatArray],
) -> LayerCosts:
    """The layered pose graph as cost arrays, without building the networkx graph.

    Same input and checks as :func:`build_pose_graph`, and ``pose_layers(layers, c)`` equals
    ``layer_costs(build_pose_graph(layers, c))`` exactly, so value iteration gives the same
    sequence either way. The planner uses this: at 1000 candidates per phase the networkx
    graph has millions of edges and takes seconds to build, value iteration milliseconds.
    """
    matrices = _checked_matrices(layers, connectivity)
    empty = [k for k, layer in enumerate(layers) if not layer]
    if empty:
        raise InfeasibleSequenceError(f"no candidate pose in phase(s) {empty}")
    return LayerCosts(
        ids=[[node.id for node in layer] for layer in layers],
        pose_costs=[np.array([float(node.pose_cost) for node in layer], dtype=float)
                    for layer in layers],
        edge_costs=[m.copy() for m in matrices],  # finite or +inf (checked)
    )


def build_pose_graph(
    layers: Sequence[Sequence[NodeData]],
    connectivity: Connectivity | Sequence[FloatArray],
) -> nx.DiGraph:
    """Layered pose graph: one layer per phase, edges only from layer k to layer k+1.

    ``connectivity`` is either a callable ``(layer_k, layer_k+1) -> (N_k, N_k+1)`` costs or the
    precomputed list of those ``L - 1`` matrices. Non-finite pose costs and NaN edge costs are
    rejected (an infeasible candidate should not be offered as a node); ``+inf`` edge costs
    mean the two poses are not connected. For value iteration alone, :func:`pose_layers`
    gives the same costs without the graph.
    """
    matrices = _checked_matrices(layers, connectivity)
    import networkx as nx

    graph = nx.DiGraph(n_layers=len(layers))  # remembers layers that end up empty
    for k, layer in enumerate(layers):
        graph.add_nodes_from(
            (node.id, {"phase": k, "index": i, "pose_cost": float(node.pose_cost),
                       "data": node.data})
            for i, node in enumerate(layer)
        )
    for k, cost in enumerate(matrices):
        finite = np.isfinite(cost)
        ids_b = [n.id for n in layers[k + 1]]
        # networkx's own adjacency dicts, filled a row at a time: add_edges_from checks and
        # copies per edge, ~4x slower at millions of edges. A DiGraph keeps one attribute
        # dict per edge, shared by _succ[u][v] and _pred[v][u].
        succ, pred = graph._succ, graph._pred
        for i, node in enumerate(layers[k]):
            cols = np.flatnonzero(finite[i])
            targets = [ids_b[j] for j in cols.tolist()]
            attrs = [{"cost": c} for c in cost[i, cols].tolist()]
            succ[node.id].update(zip(targets, attrs, strict=True))
            u = node.id
            for v, attr in zip(targets, attrs, strict=True):
                pred[v][u] = attr
    return graph


@dataclass(frozen=True)
class LayerCosts:
    """The numeric content of a pose graph, in layer order, ready for vectorized sweeps."""

    ids: list[list[Hashable]]
    pose_costs: list[FloatArray]
    edge_costs: list[FloatArray]  # (N_k, N_k+1), +inf where there is no edge


def layer_costs(graph: nx.DiGraph) -> LayerCosts:
    """Extract per-layer pose-cost vectors and edge-cost matrices from the graph, once.

    Layers come from the ``phase`` attribute and keep the ``index`` order when present, so a
    graph edited by hand still works; edges that skip or go back a layer are rejected because
    Eq. 4 on such a graph is not what the planner means.
    """
    by_phase: dict[int, list[tuple[float, int, Hashable]]] = {}
    for order, (node, attrs) in enumerate(graph.nodes(data=True)):
        if "phase" not in attrs or "pose_cost" not in attrs:
            raise ValueError(f"node {node!r} lacks 'phase' or 'pose_cost'")
        key = (float(attrs.get("index", np.inf)), order, node)
        by_phase.setdefault(int(attrs["phase"]), []).append(key)
    n_layers = max(by_phase) + 1 if by_phase else 0
    n_layers = max(n_layers, int(graph.graph.get("n_layers", 0)))
    if sorted(by_phase) != list(range(n_layers)):
        empty = sorted(set(range(n_layers)) - set(by_phase))
        raise InfeasibleSequenceError(f"no candidate pose in phase(s) {empty}")
    ids = [[node for *_, node in sorted(by_phase[k])] for k in range(n_layers)]
    # One integer per node so that each edge costs a single dict lookup; the rest is numpy.
    flat = [node for layer in ids for node in layer]
    number = {node: g for g, node in enumerate(flat)}
    phase_arr = np.concatenate([np.full(len(layer), k) for k, layer in enumerate(ids)] or [[]])
    pos_arr = np.concatenate([np.arange(len(layer)) for layer in ids] or [[]]).astype(np.intp)
    pose = [np.array([graph.nodes[n]["pose_cost"] for n in layer], dtype=float) for layer in ids]
    edges = [np.full((len(ids[k]), len(ids[k + 1])), np.inf) for k in range(n_layers - 1)]
    # The raw dict-of-dicts (what networkx's own algorithms iterate) and map + itemgetter: the
    # public views go through Python __getitem__ per edge and made this loop ~3x slower.
    succ = graph._succ
    get_cost = operator.itemgetter("cost")
    for k, layer in enumerate(ids):
        for i, u in enumerate(layer):
            nbrs = succ[u]
            if not nbrs:
                continue
            targets = np.fromiter(map(number.__getitem__, nbrs), dtype=np.intp, count=len(nbrs))
            if k == n_layers - 1 or np.any(phase_arr[targets] != k + 1):
                raise ValueError(f"node {u!r} has an edge that does not go to layer {k + 1}")
            vals = np.fromiter(map(get_cost, nbrs.values()), dtype=float, count=len(nbrs))
            edges[k][i, pos_arr[targets]] = vals
    return LayerCosts(ids=ids, pose_costs=pose, edge_costs=edges)


def value_iteration(
    graph: nx.DiGraph | LayerCosts, max_sweeps: int | None = None
) -> tuple[dict[Hashable, float], dict[Hashable, Hashable | None], int]:
    """Eq. 4 by synchronous sweeps; returns ``(values, successors, sweeps)``.

    ``V`` starts at ``C_p`` everywhere (exact for the last layer). Each sweep computes every
    layer's new values from the *previous* sweep's values, so layer L-1-d is exact after d
    sweeps and one more sweep confirms nothing changed: ``sweeps <= L``. The stopping test is
    exact equality, which is reached because once a layer's inputs stop changing its update
    is the same floating-point computation. Nodes with no path to the last layer get
    ``V = inf`` and successor ``None``; last-layer nodes have successor ``None``.
    """
    costs = graph if isinstance(graph, LayerCosts) else layer_costs(graph)
    n_layers = len(costs.ids)
    if n_layers == 0:
        return {}, {}, 0
    limit = n_layers + 1 if max_sweeps is None else max_sweeps
    values = [c.copy() for c in costs.pose_costs]
    best = [np.zeros(len(layer), dtype=np.intp) for layer in costs.ids]
    sweeps = 0
    scratch = [np.empty_like(c) for c in costs.edge_costs]  # reused: no allocation per sweep
    while sweeps < limit:
        sweeps += 1
        new = list(values)
        new[-1] = costs.pose_costs[-1]
        for k in range(n_layers - 1):
            total = np.add(costs.edge_costs[k], values[k + 1][None, :], out=scratch[k])
            if total.shape[1]:
                best[k] = np.argmin(total, axis=1)
                chosen = np.take_along_axis(total, best[k][:, None], axis=1)[:, 0]
                new[k] = costs.pose_costs[k] + chosen
            else:
                new[k] = np.full(total.shape[0], np.inf)
        changed = any(not np.array_equal(new[k], values[k]) for k in range(n_layers))
        values = new
        if not changed:
            break
    else:
        raise RuntimeError(f"value iteration did not converge in {limit} sweeps")
    value_of: dict[Hashable, float] = {}
    successor: dict[Hashable, Hashable | None] = {}
    for k, layer in enumerate(costs.ids):
        for i, node in enumerate(layer):
            value_of[node] = float(values[k][i])
            if k < n_layers - 1 and np.isfinite(values[k][i]):
                successor[node] = costs.ids[k + 1][int(best[k][i])]
            else:
                successor[node] = None
    return value_of, successor, sweeps


def best_sequence(graph: nx.DiGraph | LayerCosts) -> tuple[list[Hashable], float]:
    """The least-cost pose sequence (one node per layer, first to last) and its total cost.

    Starts from the layer-0 node of least value and follows Eq. 5's successors. The total is
    the sum of all pose costs on the path plus all connectivity costs between them. Raises
    :class:`InfeasibleSequenceError` if no path crosses every layer.
    """
    costs = graph if isinstance(graph, LayerCosts) else layer_costs(graph)
    if not costs.ids:
        raise InfeasibleSequenceError("the pose graph has no layers")
    values, successor, _ = value_iteration(costs)
    first = min(costs.ids[0], key=lambda n: values[n])
    total = values[first]
    if not np.isfinite(total):
        raise InfeasibleSequenceError("no sequence of connected poses crosses every phase")
    path: list[Hashable] = [first]
    while (nxt := successor[path[-1]]) is not None:
        path.append(nxt)
    return path, total
