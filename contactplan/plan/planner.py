"""Offline planning of a whole task: candidates in parallel, then the best pose sequence.

Candidates are independent, so they are solved over a local process pool; each worker
builds its own robot model once. Results are gathered in candidate order, so a parallel
plan is identical to a serial one.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections import Counter
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contactplan import __version__
from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel
from contactplan.plan.candidates import (
    CandidateDescriptor,
    nominal_configurations,
    phase_candidates,
)
from contactplan.plan.evaluate import Context, evaluate, evaluate_in_worker, init_worker
from contactplan.plan.graph import (
    InfeasibleSequenceError,
    NodeData,
    best_sequence,
    build_pose_graph,
    connectivity_costs,
)
from contactplan.plan.graph import value_iteration as run_value_iteration
from contactplan.plan.kept import disconnect_slides, kept_contacts
from contactplan.plan.planfile import PLAN_FORMAT, display_path
from contactplan.plan.transitions import moving_points, support_pose
from contactplan.spec.project import LoadedTask

Progress = Callable[[int, int], None]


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


def _solve_all(loaded: LoadedTask, descriptors: list[CandidateDescriptor], workers: int,
               progress: Progress | None) -> list[dict[str, Any]]:
    total = len(descriptors)
    results: list[dict[str, Any]] = []
    if workers <= 1 or total <= 1:
        ctx = Context.from_task(loaded)
        for i, d in enumerate(descriptors):
            results.append(evaluate(ctx, d))
            if progress:
                progress(i + 1, total)
        return results
    # fork: workers inherit the imported modules; each still builds its own models
    context = multiprocessing.get_context("fork")
    chunk = max(1, total // (workers * 8))
    with ProcessPoolExecutor(workers, mp_context=context, initializer=init_worker,
                             initargs=(str(loaded.task_path),)) as pool:
        for i, record in enumerate(pool.map(evaluate_in_worker, descriptors, chunksize=chunk)):
            results.append(record)
            if progress:
                progress(i + 1, total)
    return results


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


def plan_task(loaded: LoadedTask, workers: int | None = None,
              progress: Progress | None = None) -> tuple[dict[str, Any], list[PhaseReport]]:
    """Plan a task; returns the plan document and per-phase reports.

    Raises `InfeasiblePlanError` (carrying the document) when some phase has no feasible pose.
    """
    started = time.perf_counter()
    workers = workers or os.cpu_count() or 1
    robot = RobotModel(loaded.urdf_path, loaded.robot)
    env = Environment.from_spec(loaded.environment)
    nominals = nominal_configurations(loaded, robot)
    descriptors = [d for p in range(len(loaded.task.phases))
                   for d in phase_candidates(loaded, env, p, nominals[p])]
    records = _solve_all(loaded, descriptors, workers, progress)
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
        "joint_names": robot.joint_names,
        "gravity": [0.0, 0.0, -9.81],
        "robot_mass": robot.mass,
        "phases": [{"name": phase.name, "candidates": records_of_phase}
                   for phase, records_of_phase in zip(loaded.task.phases, by_phase, strict=True)],
        "sequence": [],
        "total_cost": None,
        "generator": f"contactplan {__version__}",
    }
    if any(r.feasible == 0 for r in reports):
        document["planning_time"] = time.perf_counter() - started
        raise InfeasiblePlanError(reports, document)
    try:
        sequence, total, sweeps = best_pose_sequence(loaded, by_phase)
    except InfeasibleSequenceError:
        document["planning_time"] = time.perf_counter() - started
        raise InfeasiblePlanError(reports, document, disconnection(loaded, by_phase)) from None
    document["transitions"] = support_poses(loaded, descriptors, by_phase, sequence)
    document["sequence"] = sequence
    document["total_cost"] = total
    document["value_iteration_sweeps"] = sweeps
    document["planning_time"] = time.perf_counter() - started
    return document, reports


def support_poses(loaded: LoadedTask, descriptors: list[CandidateDescriptor],
                  by_phase: list[list[dict[str, Any]]], sequence: list[str]
                  ) -> list[dict[str, Any]]:
    """For each transition that lifts contacts, the pose balanced without them."""
    transitions = {t.from_: t for t in loaded.task.transitions}
    by_id = {f"{loaded.task.phases[d.phase].name}/{d.index}": d for d in descriptors}
    records = {r["id"]: r for layer in by_phase for r in layer}
    ctx: Context | None = None
    out = []
    for k, node in enumerate(sequence[:-1]):
        phase = loaded.task.phases[k]
        transition = transitions.get(phase.name)
        moving = moving_points(transition) if transition else []
        entry: dict[str, Any] = {"from": phase.name, "to": loaded.task.phases[k + 1].name,
                                 "support_pose": None}
        if moving:
            ctx = ctx or Context.from_task(loaded)
            entry["support_pose"] = support_pose(ctx, by_id[node], records[node]["q"], moving)
        out.append(entry)
    return out


def disconnection(loaded: LoadedTask, by_phase: list[list[dict[str, Any]]]) -> str:
    """Why no sequence crosses every phase: the first transition whose kept contacts slide
    between every pair of feasible poses (with the smallest slide found)."""
    tolerance = loaded.task.connectivity.kept_contact_tolerance or 0.0
    for k in range(len(by_phase) - 1):
        a = [r for r in by_phase[k] if r["feasible"]]
        b = [r for r in by_phase[k + 1] if r["feasible"]]
        kept = kept_contacts(loaded.task, k)
        if not kept or not a or not b:
            continue
        ka = np.array([[r["points"][n] for n in kept] for r in a])
        kb = np.array([[r["points"][n] for n in kept] for r in b])
        slide = np.linalg.norm(ka[:, None] - kb[None], axis=-1).max(axis=-1)
        if slide.min() > tolerance:
            names = ", ".join(kept)
            return (f"transition '{loaded.task.phases[k].name}' -> "
                    f"'{loaded.task.phases[k + 1].name}': every pair of feasible poses moves a "
                    f"kept contact ({names}) by more than {tolerance} m (smallest: "
                    f"{slide.min():.3f} m); sample those contacts at the same locations in both "
                    "phases, or raise connectivity.kept_contact_tolerance")
    return "no sequence of connected poses crosses every phase"


def best_pose_sequence(loaded: LoadedTask, by_phase: list[list[dict[str, Any]]]
                       ) -> tuple[list[str], float, int]:
    """Value iteration over the layered pose graph of the feasible candidates."""
    layers = [[r for r in records if r["feasible"]] for records in by_phase]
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
            ka = np.array([[r["points"][n] for n in kept] for r in a]).reshape(len(a), len(kept), 3)
            kb = np.array([[r["points"][n] for n in kept] for r in b]).reshape(len(b), len(kept), 3)
            cost = disconnect_slides(cost, ka, kb, tolerance)
        matrices.append(cost)
    graph = build_pose_graph([[NodeData(r["id"], r["pose_cost"]) for r in layer]
                              for layer in layers], matrices)
    _, _, sweeps = run_value_iteration(graph)
    sequence, total = best_sequence(graph)
    return [str(s) for s in sequence], float(total), int(sweeps)
