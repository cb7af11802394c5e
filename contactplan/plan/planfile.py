"""plan.json: writing, reading, and the content-hash cache that lets `run` reuse a plan.

The format is a contract (docs/plan-format.md): anyone can verify a plan's static
equilibrium from this file and the URDF alone.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import secrets
from pathlib import Path
from typing import Any

from contactplan import __version__
from contactplan.spec.project import LoadedTask

PLAN_FORMAT = "contactplan.plan/1"
CACHE_DIR = Path(os.environ.get("CONTACTPLAN_CACHE", ".contactplan-cache"))


class PlanFileError(ValueError):
    """A plan file that is missing, unreadable or of another format."""


def display_path(path: Path) -> str:
    """A path relative to the working directory when it lies below it, else absolute."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path.resolve())


def _finite(value: Any) -> Any:
    """JSON has no NaN or infinity: a failed candidate's undefined numbers become null."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def write_plan(document: dict[str, Any], path: Path) -> None:
    """Write atomically: readers see the old file or the whole new one. The temporary file
    is unique to this writer, so two processes caching the same plan at once (two runs of
    one task, parallel test workers) cannot write into each other's."""
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(_finite(document), indent=1, allow_nan=False) + "\n"
    # named, not mkstemp'd: the file gets the permissions any new file gets (mkstemp: 0600)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        tmp.write_text(text)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def read_plan(path: Path) -> dict[str, Any]:
    try:
        document = json.loads(Path(path).read_text())
    except FileNotFoundError:
        raise PlanFileError(f"{path}: file not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PlanFileError(f"{path}: not a readable JSON plan ({exc})") from None
    if not isinstance(document, dict) or document.get("format") != PLAN_FORMAT:
        raise PlanFileError(f"{path}: not a {PLAN_FORMAT} file")
    return document


def read_plan_for(loaded: LoadedTask, path: Path) -> dict[str, Any]:
    """A given plan file, checked to be for this task's robot (same actuated joints)."""
    document = read_plan(path)
    joints = [j.name for j in loaded.urdf.actuated]
    if sorted(document.get("joint_names", [])) != sorted(joints):
        raise PlanFileError(f"{path}: the plan is for another robot (its joints differ from "
                            f"{loaded.urdf_path.name})")
    phases = [p.name for p in loaded.task.phases]
    sequence = document.get("sequence") or []
    if not sequence:
        raise PlanFileError(f"{path}: the plan has no pose sequence (its planning failed; "
                            "`contactplan plan` says why)")
    if [str(node).split("/")[0] for node in sequence] != phases:
        raise PlanFileError(f"{path}: the plan's sequence does not match the task's phases "
                            f"({', '.join(phases)})")
    return document


def content_hash(loaded: LoadedTask) -> str:
    """Hash of every input file, the planner's source and version: equal hash, equal plan."""
    digest = hashlib.sha256(__version__.encode())
    # the planner's own code is an input too: a changed planner must not reuse an old plan
    package = Path(__file__).resolve().parents[1]
    for source in sorted([*package.glob("plan/*.py"), *package.glob("spec/*.py"),
                          *package.glob("model/*.py")]):
        digest.update(source.read_bytes())
    for path in loaded.files():
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cached_plan_path(loaded: LoadedTask) -> Path:
    return CACHE_DIR / f"{loaded.task.name}-{content_hash(loaded)}" / "plan.json"


MOVE_DEPTH_TOLERANCE = 0.005  # m a move may go deeper than its end poses before it is reported


def start_configuration(document: dict[str, Any]) -> list[float]:
    """The configuration a run starts from: the chosen pose of the first phase (`q`)."""
    first = document["sequence"][0]
    for phase in document["phases"]:
        for candidate in phase["candidates"]:
            if candidate["id"] == first:
                return list(candidate["q"])
    raise ValueError(f"plan: the sequence's first pose '{first}' is not among the candidates")


def colliding_moves(document: dict[str, Any]) -> list[dict[str, Any]]:
    """The body moves of the chosen sequence that pass into the environment deeper than their
    two end poses already are (by MOVE_DEPTH_TOLERANCE). Measured with the exact geometry
    (`exact_clearance` of the move and of its end poses, along the way the executor goes:
    through the via poses) when the plan has it, else with the planner's sphere model (plans
    written before it). The plan is returned anyway (the lazy move search gives up after 60
    searches), and the user should know.

    One entry per such move: `from`, `to`, `move` (as in `via_poses`), `clearance` [m],
    `ends` (the deeper end pose's own clearance [m]), `pair` (`link/body`, when known) and
    `geometry` ("exact" or "spheres")."""
    by_id = {c["id"]: c for phase in document.get("phases", []) for c in phase["candidates"]}
    sequence = document.get("sequence", [])
    out = []
    for k, transition in enumerate(document.get("transitions", [])):
        support = transition.get("support_pose") or {}
        pose = {"a": by_id.get(sequence[k], {}) if k < len(sequence) else {},
                "b": by_id.get(sequence[k + 1], {}) if k + 1 < len(sequence) else {},
                "support": support}
        for move in transition.get("via_poses", []):
            exact = move.get("exact_clearance")
            if exact is not None:
                clearance, pair, geometry, key = exact, move.get("exact_pair"), "exact", \
                    "exact_clearance"
            else:
                through_vias = move.get("via_clearance")
                clearance = move["blend_clearance"] if through_vias is None else through_vias
                pair = move.get("blend_pair") if through_vias is None else None
                geometry, key = "spheres", "penetration"
            if clearance is None:
                continue
            ends = min(float(pose[end].get(key, math.inf)) for end in move["move"].split(">"))
            if clearance < min(0.0, ends) - MOVE_DEPTH_TOLERANCE:
                out.append({"from": transition["from"], "to": transition["to"],
                            "move": move["move"], "clearance": float(clearance),
                            "ends": ends if math.isfinite(ends) else None,
                            "pair": pair, "geometry": geometry})
    return out


SWING_REACH_TOLERANCE = 0.01  # m a swing's frame may stay from its arc before it is reported


def unreachable_swings(document: dict[str, Any]) -> list[dict[str, Any]]:
    """The swings of the chosen sequence whose limb cannot follow the controller's arc
    (`swing_checks` farther than SWING_REACH_TOLERANCE from it): such a foot comes down early
    and lands short of its target. One entry per swing: `from`, `to` and the check's record
    (`swing`, `frame`, `reach_error` [m], `at` (0..1 along the arc), `joints_at_limit`)."""
    out = []
    for transition in document.get("transitions", []):
        for check in transition.get("swing_checks", []):
            if check["reach_error"] > SWING_REACH_TOLERANCE:
                out.append({"from": transition["from"], "to": transition["to"], **check})
    return out


def colliding_swings(document: dict[str, Any]) -> list[dict[str, Any]]:
    """The swings of the chosen sequence whose limb, following the arc, passes into the
    environment deeper than it already is at lift-off or in the landing pose (by
    MOVE_DEPTH_TOLERANCE; `swing_checks` with a `clearance`, exact geometry): the body stays
    on its support pose while the limb swings, so a landing pose clear of a seat edge can
    still have the thigh hit it on the way. One entry per swing: `from`, `to` and the
    check's record."""
    out = []
    for transition in document.get("transitions", []):
        for check in transition.get("swing_checks", []):
            clearance = check.get("clearance")
            if clearance is None:
                continue
            if clearance < min(0.0, check["clearance_ends"]) - MOVE_DEPTH_TOLERANCE:
                out.append({"from": transition["from"], "to": transition["to"], **check})
    return out


def passed_poses(document: dict[str, Any]) -> list[dict[str, Any]]:
    """Every pose record of the chosen sequence the controller passes through, in order: the
    chosen candidates, the feasible support poses and the feasible via poses."""
    by_id = {c["id"]: c for phase in document.get("phases", []) for c in phase["candidates"]}
    sequence = document.get("sequence", [])
    transitions = document.get("transitions", [])
    out = []
    for k, node in enumerate(sequence):
        if node in by_id:
            out.append(by_id[node])
        if k < len(transitions):
            support = transitions[k].get("support_pose")
            if support and support.get("feasible"):
                out.append(support)
            out += [v["pose"] for move in transitions[k].get("via_poses", [])
                    for v in move.get("poses", []) if v["pose"].get("feasible")]
    return out


def close_to_obstacles(document: dict[str, Any], margins: dict[str, float]
                       ) -> list[dict[str, Any]]:
    """The poses the controller passes through (`passed_poses`) that keep less than half of
    their phase's collision margin (`margins`: phase name -> margin [m], 0 without a
    collision cost) from an obstacle, by the exact geometry (`obstacle_clearance`; plans
    written before it have none): the collision cost is a hinge, so a pose may end inside
    its margin, and the executed body, centimetres off its plan, then touches the obstacle.
    Half the margin is what the moves between poses are held to (`plan/paths.py`). One entry
    per pose: `pose` (its id), `phase`, `clearance` [m], `pair`, `margin` [m]."""
    out = []
    for record in passed_poses(document):
        clearance = record.get("obstacle_clearance")
        phase = str(record["id"]).split("/")[0]
        margin = margins.get(phase, 0.0)
        if clearance is None or margin <= 0.0 or clearance >= 0.5 * margin:
            continue
        out.append({"pose": record["id"], "phase": phase, "clearance": float(clearance),
                    "pair": record.get("obstacle_pair"), "margin": margin})
    return out
