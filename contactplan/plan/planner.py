"""Offline planning of a whole task: candidates in parallel, then the best pose sequence.

Candidates are independent, so they are solved over a local process pool of forked
workers that inherit the parent's robot model and optimizer. Results are gathered in
candidate order, so a parallel plan is identical to a serial one.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactplan import __version__
from contactplan.parallel import exit_with_parent
from contactplan.plan import evaluate as _evaluate
from contactplan.plan.candidates import (
    CandidateDescriptor,
    nominal_configurations,
    phase_candidates,
)
from contactplan.plan.evaluate import (
    Context,
    Start,
    adopt_context,
    evaluate,
    evaluate_in_worker,
)
from contactplan.plan.graph import (
    InfeasibleSequenceError,
    NodeData,
    best_sequence,
    connectivity_costs,
    pose_layers,
)
from contactplan.plan.graph import value_iteration as run_value_iteration
from contactplan.plan.kept import disconnect_slides, kept_contacts, kept_corners
from contactplan.plan.paths import PathChecker, lazy_best_sequence
from contactplan.plan.planfile import PLAN_FORMAT, display_path
from contactplan.plan.swings import swing_checks
from contactplan.plan.transitions import moving_points, support_in_worker, support_pose
from contactplan.plan.via import via_pose
from contactplan.spec.project import LoadedTask

Progress = Callable[[int, int], None]


# node cost added to a candidate whose support pose lost its force margin (~ a whole plan's
# connectivity cost: any connected alternative is preferred)
EDGE_SUPPORT_PENALTY = 1.0e4


@dataclass
class PhaseReport:
    """What a user wants to know about one phase's candidates."""

    name: str
    candidates: int
    feasible: int
    best_cost: float | None
    solve_time: float
    reasons: dict[str, int] = field(default_factory=dict)


class InfeasiblePlanError(Exception):
    """Some phase has no feasible candidate; carries a per-phase diagnosis."""

    def __init__(self, reports: list[PhaseReport], document: dict[str, Any],
                 message: str | None = None) -> None:
        self.reports = reports
        self.document = document
        if message is not None:
            super().__init__(message)
            return
        bad = [r for r in reports if r.feasible == 0]
        lines = []
        for r in bad:
            ranked = sorted(r.reasons.items(), key=lambda item: -item[1])
            reasons = ", ".join(f"{k} {v}" for k, v in ranked)
            lines.append(f"phase '{r.name}': 0 of {r.candidates} candidates feasible ({reasons})")
        super().__init__("; ".join(lines))


def _init_worker(ctx: Context, parent: int) -> None:
    """A plan worker: the parent's models, and no life beyond the planning process's."""
    adopt_context(ctx)
    exit_with_parent(parent)


def _pool(ctx: Context, workers: int) -> ProcessPoolExecutor:
    """The process pool of a plan: forked workers inherit the imported modules and the
    parent's models (adopt_context). One pool serves every parallel stage (candidates,
    support poses, via poses), so the workers are forked once."""
    context = multiprocessing.get_context("fork")
    return ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker,
                               initargs=(ctx, os.getpid()))


def _solve_all(loaded: LoadedTask, descriptors: list[CandidateDescriptor], workers: int,
               progress: Progress | None, ctx: Context | None = None,
               pool: ProcessPoolExecutor | None = None,
               then: Callable[[CandidateDescriptor, dict[str, Any]], None] | None = None,
               starts: list[Start] | None = None, done: int = 0, total: int | None = None
               ) -> list[dict[str, Any]]:
    """Every candidate's record, in candidate order, each solved from its entry of `starts`
    (default: the nominal pose). With a pool, `then(descriptor, record)` is called as each
    record arrives (in order), e.g. to queue more work behind the candidates. Progress
    counts from `done` of `total` (default: these candidates)."""
    total = total or len(descriptors)
    starts = starts or [None] * len(descriptors)
    results: list[dict[str, Any]] = []
    ctx = ctx or Context.from_task(loaded)
    if workers <= 1 or len(descriptors) <= 1:
        for i, (d, start) in enumerate(zip(descriptors, starts, strict=True)):
            results.append(evaluate(ctx, d, start))
            if then is not None:
                then(d, results[-1])
            if progress:
                progress(done + i + 1, total)
        return results
    # One candidate per task: candidates take from 1 to 100 QP iterations, so larger chunks
    # leave one worker with a long tail; a task costs well under a millisecond of IPC.
    own = pool is None
    pool = pool or _pool(ctx, workers)
    try:
        futures = [pool.submit(evaluate_in_worker, job)
                   for job in zip(descriptors, starts, strict=True)]
        for i, (d, future) in enumerate(zip(descriptors, futures, strict=True)):
            record = future.result()
            results.append(record)
            if then is not None:
                then(d, record)
            if progress:
                progress(done + i + 1, total)
    finally:
        if own:
            pool.shutdown()
    return results


def seeds(descriptors: list[CandidateDescriptor]) -> list[int | None]:
    """Per candidate, the position (in `descriptors`) of the candidate its warm start comes
    from: the first candidate of its phase and nominal pose (None: it is that first one, and
    starts from the nominal pose)."""
    first: dict[tuple[int, int], int] = {}
    out: list[int | None] = []
    for i, d in enumerate(descriptors):
        key = (d.phase, d.nominal)
        out.append(first.get(key))
        first.setdefault(key, i)
    return out


def solve_candidates(loaded: LoadedTask, descriptors: list[CandidateDescriptor], workers: int,
                     progress: Progress | None, ctx: Context,
                     pool: ProcessPoolExecutor | None = None,
                     then: Callable[[CandidateDescriptor, dict[str, Any]], None] | None = None
                     ) -> list[dict[str, Any]]:
    """Every candidate's record, in candidate order.

    With the task's `planner.warm_start`, the first candidate of each phase and nominal pose
    is solved from the nominal pose, and the others from its solution: their contacts are a
    few centimetres apart, so they start next to their optimum (a third of the QP iterations
    on the reference task), and the order of the two stages, not the workers, fixes every start:
    a parallel plan stays identical to a serial one."""
    if not loaded.task.planner.warm_start:
        return _solve_all(loaded, descriptors, workers, progress, ctx, pool, then)
    source = seeds(descriptors)
    first = [i for i, s in enumerate(source) if s is None]
    rest = [i for i, s in enumerate(source) if s is not None]
    total = len(descriptors)
    solved = dict(zip(first, _solve_all(loaded, [descriptors[i] for i in first], workers,
                                        progress, ctx, pool, then, total=total), strict=True))
    starts: list[Start] = []
    for i in rest:
        seed = solved[source[i]]  # type: ignore[index]
        starts.append((seed["id"], seed["q"]))
    solved.update(zip(rest, _solve_all(loaded, [descriptors[i] for i in rest], workers,
                                       progress, ctx, pool, then, starts, len(first), total),
                      strict=True))
    return [solved[i] for i in range(total)]


def _reason(violation: str) -> str:
    return violation.split(":", 1)[0]


def _connectivity_points(loaded: LoadedTask, a: int, b: int) -> list[str]:
    if loaded.task.connectivity.points is not None:
        return list(loaded.task.connectivity.points)
    names: list[str] = []
    for phase in (loaded.task.phases[a], loaded.task.phases[b]):
        for contact in phase.contacts:
            if contact.point not in names:
                names.append(contact.point)
    return names


def all_candidates(loaded: LoadedTask, ctx: Context) -> list[CandidateDescriptor]:
    """Every candidate `plan_task` solves, phase by phase (deterministic: a plan's record
    `phase/index` is `all_candidates(...)` entry of that phase and index)."""
    nominals = nominal_configurations(loaded, ctx.robot)
    return [d for p in range(len(loaded.task.phases))
            for d in phase_candidates(loaded, ctx.env, p, nominals[p])]


def plan_task(loaded: LoadedTask, workers: int | None = None,
              progress: Progress | None = None) -> tuple[dict[str, Any], list[PhaseReport]]:
    """Plan a task; returns the plan document and per-phase reports.

    Raises `InfeasiblePlanError` (carrying the document) when some phase has no feasible pose.
    """
    started = time.perf_counter()
    workers = workers or os.cpu_count() or 1
    ctx = Context.from_task(loaded)  # one set of models: candidates, workers, support poses
    descriptors = all_candidates(loaded, ctx)
    pool = _pool(ctx, workers) if workers > 1 and len(descriptors) > 1 else None
    try:
        return _plan(loaded, ctx, descriptors, workers, progress, pool, started)
    finally:
        if pool is not None:  # support poses queued for a plan that failed are not solved
            pool.shutdown(cancel_futures=True)


def _plan(loaded: LoadedTask, ctx: Context, descriptors: list[CandidateDescriptor],
          workers: int, progress: Progress | None, pool: ProcessPoolExecutor | None,
          started: float) -> tuple[dict[str, Any], list[PhaseReport]]:
    """`plan_task` with its models, candidates and process pool (None: serial)."""
    # with a pool, each feasible candidate's support pose is queued as soon as the candidate
    # is solved: the workers go on to them without waiting for the last candidates
    pending: dict[str, Future[dict[str, Any]]] = {}
    then = None if pool is None else _support_queue(loaded, pool, pending)
    records = solve_candidates(loaded, descriptors, workers, progress, ctx, pool, then)
    by_phase: list[list[dict[str, Any]]] = [[] for _ in loaded.task.phases]
    for d, record in zip(descriptors, records, strict=True):
        by_phase[d.phase].append(record)
    reports = []
    for phase, records_of_phase in zip(loaded.task.phases, by_phase, strict=True):
        feasible = [r for r in records_of_phase if r["feasible"]]
        reasons = Counter(_reason(v) for r in records_of_phase for v in r["violations"])
        reports.append(PhaseReport(
            name=phase.name,
            candidates=len(records_of_phase),
            feasible=len(feasible),
            best_cost=min((r["pose_cost"] for r in feasible), default=None),
            solve_time=sum(r["solve_time"] for r in records_of_phase),
            reasons=dict(reasons),
        ))
    document: dict[str, Any] = {
        "format": PLAN_FORMAT,
        "task": loaded.task.name,
        "robot_urdf": display_path(loaded.urdf_path),
        "joint_names": ctx.robot.joint_names,
        "gravity": [0.0, 0.0, -9.81],
        "robot_mass": ctx.robot.mass,
        "phases": [{"name": phase.name, "candidates": records_of_phase}
                   for phase, records_of_phase in zip(loaded.task.phases, by_phase, strict=True)],
        "sequence": [],
        "total_cost": None,
        "generator": f"contactplan {__version__}",
    }
    if any(r.feasible == 0 for r in reports):
        document["planning_time"] = time.perf_counter() - started
        raise InfeasiblePlanError(reports, document)
    supports = candidate_support_poses(loaded, descriptors, by_phase, ctx, workers, pool, pending)
    unsupported = _unsupported_phases(loaded, by_phase, supports)
    if unsupported:
        document["planning_time"] = time.perf_counter() - started
        raise InfeasiblePlanError(reports, document, unsupported)
    try:
        by_id = {f"{loaded.task.phases[d.phase].name}/{d.index}": d for d in descriptors}
        checker = PathChecker(ctx, by_id, supports, pool=pool, workers=workers)
        sequence, total, sweeps = best_pose_sequence(loaded, by_phase, checker)
    except InfeasibleSequenceError:
        document["planning_time"] = time.perf_counter() - started
        raise InfeasiblePlanError(reports, document, disconnection(loaded, by_phase)) from None
    document["transitions"] = support_poses(loaded, descriptors, by_phase, sequence, ctx,
                                            supports, pool)
    swing_checks(ctx, loaded, by_id, {r["id"]: r for layer in by_phase for r in layer},
                 sequence, document["transitions"])
    document["sequence"] = sequence
    document["total_cost"] = total
    document["value_iteration_sweeps"] = sweeps
    document["path_checks"] = {"searches": checker.searches, "moves_checked": len(checker.checked),
                               "moves_colliding": sum(v > 0 for v in checker.checked.values())}
    document["planning_time"] = time.perf_counter() - started
    return document, reports


def _support_queue(loaded: LoadedTask, pool: ProcessPoolExecutor,
                   pending: dict[str, Future[dict[str, Any]]]
                   ) -> Callable[[CandidateDescriptor, dict[str, Any]], None]:
    """A `_solve_all` callback that queues in `pool` the support pose of each candidate that
    `candidate_support_poses` will ask for (feasible, its phase's transition lifting
    contacts), into `pending` by candidate id."""
    transitions = {t.from_: t for t in loaded.task.transitions}
    phases = loaded.task.phases

    def queue(d: CandidateDescriptor, record: dict[str, Any]) -> None:
        transition = transitions.get(phases[d.phase].name) if d.phase < len(phases) - 1 \
            else None
        moving = moving_points(transition) if transition else []
        if moving and record["feasible"]:
            pending[record["id"]] = pool.submit(support_in_worker, (d, record["q"], moving))

    return queue


def candidate_support_poses(loaded: LoadedTask, descriptors: list[CandidateDescriptor],
                            by_phase: list[list[dict[str, Any]]], ctx: Context,
                            workers: int = 1, pool: ProcessPoolExecutor | None = None,
                            pending: dict[str, Future[dict[str, Any]]] | None = None
                            ) -> dict[str, dict[str, Any]]:
    """The support pose of every feasible candidate whose phase's transition lifts contacts.

    A pose the robot cannot leave is no use in the sequence: a candidate whose support pose
    is infeasible gets `support_feasible: false` and stays out of the pose graph. They are
    independent, so they are solved over the same kind of process pool as the candidates;
    `pending` holds those already queued there (by candidate id).
    """
    transitions = {t.from_: t for t in loaded.task.transitions}
    by_id = {f"{loaded.task.phases[d.phase].name}/{d.index}": d for d in descriptors}
    jobs: list[tuple[dict[str, Any], tuple[CandidateDescriptor, list[float], list[str]]]] = []
    for phase, records in zip(loaded.task.phases[:-1], by_phase, strict=False):
        transition = transitions.get(phase.name)
        moving = moving_points(transition) if transition else []
        if moving:
            jobs += [(r, (by_id[r["id"]], r["q"], moving)) for r in records if r["feasible"]]
    pending = pending or {}
    if all(record["id"] in pending for record, _ in jobs):
        solved = [pending[record["id"]].result() for record, _ in jobs]
    elif workers <= 1 or len(jobs) <= 1:
        solved = [support_pose(ctx, *job) for _, job in jobs]
    else:
        own = pool is None
        pool = pool or _pool(ctx, workers)
        try:
            solved = list(pool.map(support_in_worker, [job for _, job in jobs], chunksize=1))
        finally:
            if own:
                pool.shutdown()
    out: dict[str, dict[str, Any]] = {}
    for (record, _), support in zip(jobs, solved, strict=True):
        out[record["id"]] = support
        record["support_feasible"] = support["feasible"]
        record["support_margin"] = bool(support["feasible"] and support["margin"])
    return out


def usable_candidates(records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The candidates of one phase the pose graph may use: feasible, with a feasible support
    pose when the next transition lifts contacts."""
    return [r for r in records if r["feasible"] and r.get("support_feasible", True)]


def graph_pose_cost(record: dict[str, Any]) -> float:
    """A candidate's node cost in the pose graph: its pose cost, plus EDGE_SUPPORT_PENALTY when
    its support pose could not keep the force margin. Such a support pose balances the body on
    the edge of its feet: the body falls from it when it lags the plan by a centimetre, so the
    sequence uses one only when every alternative costs more than the penalty."""
    edge = not record.get("support_margin", True)
    return float(record["pose_cost"]) + (EDGE_SUPPORT_PENALTY if edge else 0.0)


def _unsupported_phases(loaded: LoadedTask, by_phase: list[list[dict[str, Any]]],
                        supports: dict[str, dict[str, Any]]) -> str | None:
    """Why a phase with feasible poses has none the robot can leave, or None."""
    problems = []
    for phase, records in zip(loaded.task.phases, by_phase, strict=True):
        feasible = [r for r in records if r["feasible"]]
        if feasible and not any(r.get("support_feasible", True) for r in feasible):
            reasons = Counter(_reason(v) for r in feasible for v in supports[r["id"]]["violations"])
            ranked = ", ".join(f"{k} {v}" for k, v in reasons.most_common())
            problems.append(f"phase '{phase.name}': none of its {len(feasible)} feasible poses "
                            f"has a feasible support pose for the next transition ({ranked})")
    return "; ".join(problems) or None


def support_poses(loaded: LoadedTask, descriptors: list[CandidateDescriptor],
                  by_phase: list[list[dict[str, Any]]], sequence: list[str],
                  ctx: Context | None = None,
                  supports: dict[str, dict[str, Any]] | None = None,
                  pool: ProcessPoolExecutor | None = None) -> list[dict[str, Any]]:
    """For each transition that lifts contacts, the pose balanced without them; and the via
    poses of its moves. The moves are independent once the sequence is chosen, so with a
    `pool` they are checked (and their via poses solved) in parallel, gathered in order."""
    transitions = {t.from_: t for t in loaded.task.transitions}
    by_id = {f"{loaded.task.phases[d.phase].name}/{d.index}": d for d in descriptors}
    records = {r["id"]: r for layer in by_phase for r in layer}
    out = []
    jobs = []
    for k, node in enumerate(sequence[:-1]):
        phase = loaded.task.phases[k]
        transition = transitions.get(phase.name)
        moving = moving_points(transition) if transition else []
        entry: dict[str, Any] = {"from": phase.name, "to": loaded.task.phases[k + 1].name,
                                 "support_pose": None}
        ctx = ctx or Context.from_task(loaded)
        if moving:
            entry["support_pose"] = (supports or {}).get(node) or support_pose(
                ctx, by_id[node], records[node]["q"], moving)
        jobs.append(transition_moves(loaded, by_id[node], by_id[sequence[k + 1]],
                                     records[node]["q"], records[sequence[k + 1]]["q"],
                                     entry["support_pose"]))
        out.append(entry)
    moves = [move for job in jobs for move in job]  # every move is independent of the others
    if pool is None or len(moves) <= 1:
        assert ctx is not None or not moves
        solved = [via_pose(ctx, *move) for move in moves]  # type: ignore[arg-type]
    else:
        solved = list(pool.map(_via_in_worker, moves, chunksize=1))
    for entry, job in zip(out, jobs, strict=True):
        entry["via_poses"], solved = solved[:len(job)], solved[len(job):]
    return out


def _via_in_worker(move: Move) -> dict[str, Any]:
    """Process-pool entry: one move's blend check and via poses, with the worker's models."""
    ctx = _evaluate._CONTEXT
    assert ctx is not None, "the pool initializer did not set the models"
    return via_pose(ctx, *move)


Move = tuple[CandidateDescriptor, CandidateDescriptor, np.ndarray, np.ndarray, list[str], str]


def transition_moves(loaded: LoadedTask, here: CandidateDescriptor, there: CandidateDescriptor,
                     q_here: list[float], q_there: list[float],
                     support: dict[str, Any] | None) -> list[Move]:
    """The body moves of one transition, as the arguments of `via_pose` after its context:
    a -> support pose -> b when the support pose is feasible, else a -> b."""
    names_here = [c.point for c in loaded.task.phases[here.phase].contacts]
    names_there = {c.point for c in loaded.task.phases[there.phase].contacts}
    a, b = np.asarray(q_here), np.asarray(q_there)
    if support is not None and support["feasible"]:
        held = [n for n in names_here if n not in support["without"]]
        s = np.asarray(support["q"])
        return [(here, here, a, s, held, "a>support"),
                (there, here, s, b, [n for n in held if n in names_there], "support>b")]
    return [(there, here, a, b, [n for n in names_here if n in names_there], "a>b")]


def via_poses(loaded: LoadedTask, ctx: Context, here: CandidateDescriptor,
              there: CandidateDescriptor, q_here: list[float], q_there: list[float],
              support: dict[str, Any] | None) -> list[dict[str, Any]]:
    """The body moves of one transition, each checked for collisions along its blend, with a
    via pose where the blend collides (see plan/via.py)."""
    return [via_pose(ctx, *move)
            for move in transition_moves(loaded, here, there, q_here, q_there, support)]


def disconnection(loaded: LoadedTask, by_phase: list[list[dict[str, Any]]]) -> str:
    """Why no sequence crosses every phase: the first transition whose kept contacts slide
    between every pair of feasible poses (with the smallest slide found)."""
    tolerance = loaded.task.connectivity.kept_contact_tolerance or 0.0
    usable = [usable_candidates(records) for records in by_phase]
    for k in range(len(by_phase) - 1):
        a, b = usable[k], usable[k + 1]
        kept = kept_contacts(loaded.task, k)
        if not kept or not a or not b:
            continue
        ka = np.array([kept_corners(r, kept) for r in a])
        kb = np.array([kept_corners(r, kept) for r in b])
        slide = np.linalg.norm(ka[:, None] - kb[None], axis=-1).max(axis=-1)
        if slide.min() > tolerance:
            names = ", ".join(kept)
            return (f"transition '{loaded.task.phases[k].name}' -> "
                    f"'{loaded.task.phases[k + 1].name}': every pair of feasible poses moves a "
                    f"kept contact ({names}) by more than {tolerance} m (smallest: "
                    f"{slide.min():.3f} m); sample those contacts at the same locations in both "
                    "phases, or raise connectivity.kept_contact_tolerance")
    counts = ", ".join(f"{phase.name} {len(layer)}"
                       for phase, layer in zip(loaded.task.phases, usable, strict=True))
    return ("no sequence of connected poses crosses every phase: the kept feet connect some "
            "pairs of every transition, but no chain of them (usable poses per phase, feasible "
            f"and with a feasible support pose: {counts}); sample more locations "
            "(`samples`) so that one location works in every phase")


def best_pose_sequence(loaded: LoadedTask, by_phase: list[list[dict[str, Any]]],
                       checker: PathChecker | None = None) -> tuple[list[str], float, int]:
    """Value iteration over the layered pose graph of the feasible candidates; with a
    `checker`, the moves between consecutive poses are checked for collisions lazily and
    colliding ones penalised (plan/paths.py). Returns the sequence, its total cost
    (penalties included) and the value-iteration sweeps of the last search."""
    layers = [usable_candidates(records) for records in by_phase]
    w1 = loaded.task.connectivity.contact_weight
    w2 = loaded.task.connectivity.joint_weight
    matrices = []
    for k in range(len(layers) - 1):
        names = _connectivity_points(loaded, k, k + 1)
        a, b = layers[k], layers[k + 1]
        pa = np.array([[r["points"][n] for n in names] for r in a]).reshape(len(a), len(names), 3)
        pb = np.array([[r["points"][n] for n in names] for r in b]).reshape(len(b), len(names), 3)
        ja = np.array([r["q"][7:] for r in a])
        jb = np.array([r["q"][7:] for r in b])
        cost = connectivity_costs(pa, pb, ja, jb, w1, w2)
        tolerance = loaded.task.connectivity.kept_contact_tolerance
        if tolerance is not None:
            kept = kept_contacts(loaded.task, k)
            ka = np.array([kept_corners(r, kept) for r in a]).reshape(len(a), -1, 3)
            kb = np.array([kept_corners(r, kept) for r in b]).reshape(len(b), -1, 3)
            cost = disconnect_slides(cost, ka, kb, tolerance)
        matrices.append(cost)
    index = [{r["id"]: i for i, r in enumerate(layer)} for layer in layers]

    def search(penalties: dict[tuple[int, int, int], float]
               ) -> tuple[list[tuple[int, int]], tuple[list[str], float, int]]:
        edges = [m.copy() for m in matrices]
        for (k, i, j), extra in penalties.items():
            edges[k][i, j] += extra
        # the cost arrays alone: a networkx graph of the same (pose_graph) is for inspection
        costs = pose_layers([[NodeData(r["id"], graph_pose_cost(r)) for r in layer]
                             for layer in layers], edges)
        _, _, sweeps = run_value_iteration(costs)
        sequence, total = best_sequence(costs)
        path = [(k, index[k][str(n)]) for k, n in enumerate(sequence)]
        return path, ([str(n) for n in sequence], float(total), int(sweeps))

    if checker is None:
        return search({})[1]
    (sequence, total, sweeps), checker.searches = lazy_best_sequence(search, layers, checker)
    return sequence, total, sweeps
