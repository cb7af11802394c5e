"""What happened in a run, and where it went wrong, computed from its log alone.

`summarize(path)` returns a JSON-able dict (the `--json` output of `contactplan replay`);
`docs/replay.md` documents every key. Conventions:
- a phase spans [enter, exit/abort); a sample at the boundary belongs to the phase entered;
- errors are `other - truth` in the world frame, the truth interpolated at the other topic's
  sample times; RMS and max are over samples (the topics are logged at a fixed rate);
- a contact is a (robot link, environment body) pair; two sightings less than
  `CONTACT_MERGE_GAP_S` apart belong to one contact interval, which runs from the first
  sighting to the last.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from contactplan.analysis.balance import Overhang, balance_section
from contactplan.analysis.rolls import Roll, foot_rolls
from contactplan.analysis.rundata import (
    Joints,
    PhaseEvent,
    RunData,
    Series,
    Touch,
    effort_limits,
    load_run,
)
from contactplan.analysis.slides import Slide, foot_slides
from contactplan.analysis.unplanned import UnplannedContact, grouped, unplanned_contacts

CONTACT_MERGE_GAP_S = 0.05
MAX_OPERATOR_FINDINGS = 10
AT_LIMIT = 1.0 - 1e-9  # |effort| / limit at or above this: the joint is at its torque limit


def summarize(path: str | Path) -> dict[str, Any]:
    """The run's summary dict; raises `NotARunLog` for a file that is not a run log."""
    return summarize_run(load_run(path))


def summarize_run(run: RunData) -> dict[str, Any]:
    phases = phase_timeline(run.phase_events, run.end_s, run.start_s)
    rs = run.run_summary
    torque = torque_summary(run)
    slides = foot_slides(run)
    rolls = foot_rolls(run)
    balance, overhangs = balance_section(run, phases)
    unplanned = unplanned_contacts(run)
    summary: dict[str, Any] = {
        "file": str(run.path),
        "success": bool(rs["success"]) if rs else False,
        "reason": str(rs.get("reason", "")) if rs else "incomplete log",
        "sim_time_s": _number(rs.get("sim_time_s")) if rs else run.end_s,
        "wall_time_s": _number(rs.get("wall_time_s")) if rs else None,
        "real_time_factor": _number(rs.get("real_time_factor")) if rs else None,
        "log": log_section(run),
        "phases": phases,
        "contacts": contact_timeline(run.contacts),
        "tracking": {
            "desired_vs_truth": error_section(run.desired_position, run.truth_position, phases),
            "estimate_vs_truth": error_section(run.estimate_position, run.truth_position, phases),
            "points_model_vs_target": point_tracking(run),
        },
        "joint_tracking": joint_tracking(run.joint_commands, run.joint_states),
        "torque": torque,
        "operator_inputs": [{"time_s": t, "input": m} for t, m in run.operator_inputs],
        "foot_slides": [dataclasses.asdict(slide) for slide in slides],
        "foot_rolls": [dataclasses.asdict(roll) for roll in rolls],
        "balance": balance,
        "unplanned_contacts": [dataclasses.asdict(c) for c in unplanned],
        "findings": findings(run, phases, torque, slides, overhangs, rolls, unplanned),
    }
    return clean(summary)


# --- JSON hygiene ------------------------------------------------------------------------------


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def clean(value: Any) -> Any:
    """Plain JSON values: numpy scalars and arrays to Python, NaN and infinities to None."""
    if isinstance(value, dict):
        return {str(k): clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [clean(v) for v in value]
    if isinstance(value, np.ndarray):
        return clean(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


# --- log ---------------------------------------------------------------------------------------


def log_section(run: RunData) -> dict[str, Any]:
    info = run.info
    return {
        "status": "finished" if info.finished else "recovered",
        "finished": info.finished,
        "problem": info.problem,
        "file_bytes": info.file_bytes,
        "valid_bytes": info.valid_bytes,
        "chunks": info.chunks,
        "messages": info.messages,
        "topics": dict(sorted(info.topics.items())),
        "malformed": dict(sorted(run.malformed.items())),
        "attachments": [a.name for a in run.attachments],
        "metadata": sorted(run.metadata),
        "start_s": run.start_s,
        "end_s": run.end_s,
    }


# --- phases ------------------------------------------------------------------------------------


def phase_timeline(
    events: Iterable[PhaseEvent], log_end_s: float | None, log_start_s: float | None = None
) -> list[dict[str, Any]]:
    """One entry per phase visit, in order. `result`: exit, abort, `open` (still running when
    the log ends) or `interrupted` (another phase was entered without an exit event).

    An exit or abort without its enter event (an initial phase the state machine starts in
    without announcing it) spans from the previous boundary, or the start of the log."""
    timeline: list[dict[str, Any]] = []
    current: dict[str, Any] | None = None

    def close(end: float, result: str, reason: str) -> None:
        assert current is not None
        current.update(end_s=end, duration_s=end - current["start_s"], result=result, reason=reason)
        timeline.append(current)

    for event in events:
        if event.event == "enter":
            if current is not None:
                close(event.t, "interrupted", f"no exit event before '{event.phase}' entered")
            current = {"phase": event.phase, "start_s": event.t, "enter_reason": event.reason}
            continue
        if current is None or current["phase"] != event.phase:
            if current is not None:
                close(event.t, "interrupted", f"no exit event before '{event.phase}' ended")
            start = timeline[-1]["end_s"] if timeline else log_start_s
            start = event.t if start is None else min(start, event.t)
            current = {"phase": event.phase, "start_s": start, "enter_reason": "(no enter event)"}
        close(event.t, event.event, event.reason)
        current = None
    if current is not None:
        end = max(current["start_s"], log_end_s if log_end_s is not None else current["start_s"])
        close(end, "open", "still running when the log ends")
    return timeline


def _phase_masks(t: np.ndarray, phases: list[dict[str, Any]]) -> list[np.ndarray]:
    masks = []
    for phase in phases:
        if phase["result"] == "open":
            masks.append((t >= phase["start_s"]) & (t <= phase["end_s"]))
        else:
            masks.append((t >= phase["start_s"]) & (t < phase["end_s"]))
    return masks


# --- contacts ----------------------------------------------------------------------------------


def contact_timeline(
    samples: list[tuple[float, list[Touch]]], merge_gap_s: float = CONTACT_MERGE_GAP_S
) -> list[dict[str, Any]]:
    """Intervals of each (link, body) contact, ordered by start time then link."""
    gap_ns = round(merge_gap_s * 1e9)
    last_ns = round(samples[-1][0] * 1e9) if samples else None
    open_: dict[tuple[str, str], dict[str, Any]] = {}
    done: list[dict[str, Any]] = []
    for t, touches in samples:
        t_ns = round(t * 1e9)
        seen: dict[tuple[str, str], float] = {}
        for touch in touches:
            key = (touch.link, touch.body)
            seen[key] = seen.get(key, 0.0) + touch.normal_force
        for key, force in seen.items():
            interval = open_.get(key)
            if interval is not None and t_ns - interval["last_ns"] >= gap_ns:
                done.append(open_.pop(key))
                interval = None
            if interval is None:
                interval = open_[key] = {"key": key, "first_ns": t_ns, "forces": []}
            interval["last_ns"] = t_ns
            interval["forces"].append(force)
    done.extend(open_.values())
    out = []
    for interval in sorted(done, key=lambda i: (i["first_ns"], i["key"])):
        forces = np.asarray(interval["forces"], dtype=float)
        finite = forces[np.isfinite(forces)]
        out.append(
            {
                "link": interval["key"][0],
                "body": interval["key"][1],
                "start_s": interval["first_ns"] / 1e9,
                "end_s": interval["last_ns"] / 1e9,
                "duration_s": (interval["last_ns"] - interval["first_ns"]) / 1e9,
                "samples": len(forces),
                "peak_force_n": float(finite.max()) if len(finite) else None,
                "mean_force_n": float(finite.mean()) if len(finite) else None,
                "at_log_end": interval["last_ns"] == last_ns,
            }
        )
    return out


# --- pelvis errors -----------------------------------------------------------------------------


def aligned_error(other: Series, truth: Series) -> tuple[np.ndarray, np.ndarray]:
    """(t, other - truth) at the samples of `other` that lie inside the truth's time span."""
    if len(other) == 0 or len(truth) == 0:
        return np.zeros(0), np.zeros((0, other.v.shape[1]))
    inside = (other.t >= truth.t[0]) & (other.t <= truth.t[-1])
    t = other.t[inside]
    if len(truth) == 1:
        reference = np.repeat(truth.v[:1], len(t), axis=0)
    else:
        reference = np.column_stack(
            [np.interp(t, truth.t, truth.v[:, i]) for i in range(truth.v.shape[1])]
        )
    return t, other.v[inside] - reference


def error_stats(t: np.ndarray, error: np.ndarray) -> dict[str, Any]:
    """RMS and max of an error signal (n, 3); samples holding NaN are counted, not used."""
    finite = np.isfinite(error).all(axis=1)
    e, te = error[finite], t[finite]
    out: dict[str, Any] = {"samples": int(finite.sum()), "nonfinite_samples": int((~finite).sum())}
    if len(e) == 0:
        return out | {
            "rms_m": None,
            "rms_norm_m": None,
            "mean_m": None,
            "max_abs_m": None,
            "max_norm_m": None,
            "max_time_s": None,
        }
    norm = np.linalg.norm(e, axis=1)
    k = int(np.argmax(norm))
    return out | {
        "rms_m": np.sqrt(np.mean(e**2, axis=0)).tolist(),
        "rms_norm_m": float(np.sqrt(np.mean(norm**2))),
        "mean_m": e.mean(axis=0).tolist(),
        "max_abs_m": np.abs(e).max(axis=0).tolist(),
        "max_norm_m": float(norm[k]),
        "max_time_s": float(te[k]),
    }


def error_section(other: Series, truth: Series, phases: list[dict[str, Any]]) -> dict[str, Any]:
    t, error = aligned_error(other, truth)
    per_phase = [
        {"phase": p["phase"], "start_s": p["start_s"], **error_stats(t[m], error[m])}
        for p, m in zip(phases, _phase_masks(t, phases), strict=True)
    ]
    return {"overall": error_stats(t, error), "per_phase": per_phase}


def point_tracking(run: RunData) -> dict[str, Any]:
    """Per tracked point (`/desired/points`): the QP model's position minus its target, while
    it moves (`moving`: a swing, an approach; the lag of the QP itself) and while it is a hard
    support (`support`). Only the controller's own model: the robot may be elsewhere."""
    out = {}
    for name, series in sorted(run.point_errors.items()):
        support = series.v[:, 3] > 0.5
        error = series.v[:, :3]
        out[name] = {"moving": error_stats(series.t[~support], error[~support]),
                     "support": error_stats(series.t[support], error[support])}
    return out


# --- joints ------------------------------------------------------------------------------------


def aligned_joint_error(commands: Joints, states: Joints) -> tuple[np.ndarray, np.ndarray]:
    """(t, commanded - measured position) (n, joints in command order) at command times."""
    index = {name: i for i, name in enumerate(states.names)}
    inside = (commands.t >= states.t[0]) & (commands.t <= states.t[-1])
    t = commands.t[inside]
    error = np.full((len(t), len(commands.names)), np.nan)
    for j, name in enumerate(commands.names):
        if name in index:
            measured = states.position[:, index[name]]
            if len(states.t) == 1:
                at_t = np.repeat(measured, len(t))
            else:
                at_t = np.interp(t, states.t, measured)
            error[:, j] = commands.position[inside, j] - at_t
    return t, error


def joint_tracking(commands: Joints | None, states: Joints | None) -> dict[str, Any]:
    """Per joint RMS and max |commanded - measured| position [rad or m]."""
    if commands is None or states is None or len(commands.t) == 0 or len(states.t) == 0:
        return {"joints": {}, "worst_joint": None}
    t, error = aligned_joint_error(commands, states)
    joints = {}
    for j, name in enumerate(commands.names):
        e = error[:, j]
        e = e[np.isfinite(e)]
        if len(e):
            k = int(np.argmax(np.abs(e)))
            joints[name] = {
                "rms": float(np.sqrt(np.mean(e**2))),
                "max_abs": float(abs(e[k])),
                "max_time_s": float(t[np.isfinite(error[:, j])][k]),
            }
    worst = max(joints, key=lambda n: joints[n]["rms"]) if joints else None
    return {"joints": joints, "worst_joint": worst}


def effort_ratio(joints: Joints, limits: dict[str, float]) -> np.ndarray:
    """|effort| / limit (n, joints); NaN for joints without a limit."""
    limit = np.array([limits.get(name, np.nan) for name in joints.names])
    return np.abs(joints.effort) / limit


def torque_summary(run: RunData) -> dict[str, Any]:
    """Peak |effort| per joint and, where limits are known, peak |effort| / limit."""
    limits, source, problem = effort_limits(run)
    joints = run.joint_states
    out: dict[str, Any] = {
        "limits_source": source,
        "limits_problem": problem,
        "joints": {},
        "peak_ratio": None,
        "peak_joint": None,
        "peak_time_s": None,
        "at_limit": [],
    }
    if joints is None or len(joints.t) == 0:
        return out
    ratio = effort_ratio(joints, limits)
    effort = np.abs(joints.effort)
    for j, name in enumerate(joints.names):
        column = np.where(np.isfinite(effort[:, j]), effort[:, j], -np.inf)
        if not np.isfinite(column).any():
            continue
        k = int(np.argmax(column))
        entry = {
            "peak_abs_effort": float(column[k]),
            "peak_time_s": float(joints.t[k]),
            "limit": limits.get(name),
            "peak_ratio": None,
        }
        if name in limits:
            entry["peak_ratio"] = float(column[k] / limits[name])
            at = np.flatnonzero(ratio[:, j] >= AT_LIMIT)
            if len(at):
                entry["first_at_limit_s"] = float(joints.t[at[0]])
                entry["time_at_limit_s"] = _sampled_duration(joints.t, ratio[:, j] >= AT_LIMIT)
                out["at_limit"].append(name)
        out["joints"][name] = entry
    rated = {n: e["peak_ratio"] for n, e in out["joints"].items() if e["peak_ratio"] is not None}
    if rated:
        worst = max(rated, key=lambda n: rated[n])
        out.update(
            peak_ratio=rated[worst],
            peak_joint=worst,
            peak_time_s=out["joints"][worst]["peak_time_s"],
        )
    return out


def _sampled_duration(t: np.ndarray, mask: np.ndarray) -> float:
    """Time covered by the samples in `mask`, each standing for the median sample period."""
    period = float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    return float(mask.sum()) * period


# --- where it went wrong -----------------------------------------------------------------------


def _first_nonfinite(name: str, t: np.ndarray, values: np.ndarray) -> tuple[float, str] | None:
    bad = ~np.isfinite(values.reshape(len(t), -1)).all(axis=1)
    if bad.any():
        return float(t[np.argmax(bad)]), f"first non-finite value on {name} (diverged?)"
    return None


def findings(run: RunData, phases: list[dict[str, Any]], torque: dict[str, Any],
             slides: list[Slide] | None = None,
             overhangs: list[Overhang] | None = None,
             rolls: list[Roll] | None = None,
             unplanned: list[UnplannedContact] | None = None) -> list[dict]:
    """Time-ordered events a user looks at first: aborts, divergence, torque limits, loaded
    feet sliding or rolling onto an edge, the centre of mass leaving the feet, contacts the
    plan did not ask for, the end."""
    found: list[tuple[float, str, str]] = []
    # after an abort the body falls onto whatever is there: those touches are its landing,
    # not a finding (they stay in `unplanned_contacts`)
    stop = min((p["end_s"] for p in phases if p["result"] == "abort"), default=math.inf)
    for c in grouped([u for u in unplanned or [] if u.start_s <= stop]):
        what = "an obstacle" if c["obstacle"] else "not a contact of the plan"
        times = "" if c["intervals"] == 1 else f" in {c['intervals']} intervals"
        found.append((c["first_s"], (
            f"{c['link']} presses on {c['body']}, {what}, from '{c['phase']}' on: "
            f"{c['duration_s']:.2f} s{times}, up to {c['peak_force']:.0f} N at "
            f"{c['peak_s']:.3f} s"), "unplanned"))
    for roll in rolls or []:
        found.append((roll.first_s, (
            f"{roll.foot} rolls onto an edge while loaded ({', '.join(roll.edge)} down): "
            f"a corner {100 * roll.lift:.1f} cm up at {roll.worst_s:.3f} s"), "roll"))
    for o in overhangs or []:
        dx, dy = o.direction
        found.append((o.start_s, (
            f"centre of mass leaves the support of {' and '.join(o.feet)} (the feet alone "
            f"carry the body): {100 * o.distance:.1f} cm outside at worst, at "
            f"{o.worst_s:.3f} s, towards world ({dx:+.2f}, {dy:+.2f})"), "balance"))
    for slide in slides or []:
        found.append((slide.first_s, (
            f"{slide.foot} slides while loaded (>= {slide.min_force:.0f} N since "
            f"{slide.start_s:.3f} s): {100 * slide.distance:.1f} cm by {slide.end_s:.3f} s"),
            "slide"))
    for p in phases:
        if p["result"] == "abort":
            found.append((p["end_s"], f"phase '{p['phase']}' aborted: {p['reason'] or '?'}",
                          "abort"))
        elif p["result"] == "interrupted":
            found.append((p["end_s"], f"phase '{p['phase']}': {p['reason']}", "abort"))
    series = [
        ("/truth/base", run.truth_position),
        ("/estimate/base", run.estimate_position),
        ("/desired/base", run.desired_position),
    ]
    for name, s in series:
        if len(s):
            hit = _first_nonfinite(name, s.t, s.v)
            if hit:
                found.append((*hit, "nonfinite"))
    for name, joints in (
        ("/joint_states", run.joint_states),
        ("/joint_commands", run.joint_commands),
    ):
        if joints is not None and len(joints.t):
            values = np.hstack([joints.position, joints.velocity, joints.effort])
            hit = _first_nonfinite(name, joints.t, values)
            if hit:
                found.append((*hit, "nonfinite"))
    for name in torque["at_limit"]:
        entry = torque["joints"][name]
        found.append(
            (
                entry["first_at_limit_s"],
                f"joint {name} reaches its torque limit ({entry['limit']:g}), "
                f"{entry['time_at_limit_s']:.3f} s at the limit in total",
                "torque",
            )
        )
    for t, message in run.operator_inputs[:MAX_OPERATOR_FINDINGS]:
        text = json.dumps(message, separators=(",", ":"))
        found.append((t, f"operator input {text[:60] + '...' if len(text) > 60 else text}",
                      "input"))
    end = run.end_s if run.end_s is not None else 0.0
    if run.run_summary is None:
        state = "recovered from an interrupted file" if not run.info.finished else "finished"
        active = phases[-1]["phase"] if phases and phases[-1]["result"] == "open" else None
        during = f" during phase '{active}'" if active else ""
        found.append((end, f"log ends{during} without a run summary ({state})", "end"))
    elif not run.run_summary.get("success"):
        found.append((end, f"run failed: {run.run_summary.get('reason', '')}", "end"))
    found.sort(key=lambda item: item[0])
    return [{"time_s": t, "what": what, "kind": kind} for t, what, kind in found]
