"""One campaign trial: draw its faults, execute the plan on the faulty emulator, score it.

`run_trial` is the unit of work both local worker processes and Ray tasks run. Its inputs
and output are plain data (a task path, the plan, the campaign as a dict, a seed), so it
pickles anywhere and its result is a JSON object. An exception inside a trial is caught and
reported as that trial's failure (`ended: "exception"`): a campaign never dies of one trial,
and the report shows how many trials failed that way, which should be none.
"""

from __future__ import annotations

import math
import shutil
import tempfile
import time
import traceback
from functools import lru_cache
from pathlib import Path
from typing import Any

from contactplan.campaign.draw import TrialDrawer
from contactplan.spec.campaign import CampaignSpec
from contactplan.spec.project import LoadedTask, load_task

# Outcome keys that differ between two runs of the same trial (timing only).
NONDETERMINISTIC = ("wall_time_s", "real_time_factor")
# Replay findings of the physical kinds (analysis/summary.py) a failed trial reports from the
# last SIGNS_WINDOW seconds before it stopped: how the body went, not only where it stopped.
SIGN_KINDS = ("roll", "slide", "balance", "torque")
SIGNS_WINDOW = 3.0  # [s]


def signs_before(findings: list[dict[str, Any]], end: float, window: float = SIGNS_WINDOW,
                 unplanned: list[dict[str, Any]] | None = None) -> list[dict[str, Any]]:
    """The physical findings (`SIGN_KINDS`) in the `window` seconds up to `end`, and the
    replay's `unplanned_contacts` that last into that window (at the window's start when
    they began before it: a torso pressing on a roof rail for 40 s is a sign of the fall at
    its end), in order."""
    start = end - window
    signs = [{"time_s": f["time_s"], "what": f["what"]} for f in findings
             if f.get("kind") in SIGN_KINDS and start <= f["time_s"] <= end]
    for c in unplanned or []:
        if c["end_s"] < start or c["start_s"] > end:
            continue
        what = "an obstacle" if c["obstacle"] else "not a contact of the plan"
        signs.append({"time_s": max(c["start_s"], start), "what": (
            f"{c['link']} presses on {c['body']}, {what}, since {c['start_s']:.3f} s: up to "
            f"{c['peak_force']:.0f} N")})
    return sorted(signs, key=lambda sign: sign["time_s"])


@lru_cache(maxsize=4)
def _loaded(task_path: str) -> LoadedTask:
    return load_task(task_path)


def drawer(task_path: str, plan: dict[str, Any], campaign: dict[str, Any]) -> TrialDrawer:
    """The trial drawer of a campaign (validated again: workers get plain data)."""
    return TrialDrawer(CampaignSpec.model_validate(campaign), _loaded(task_path), plan)


def _failure_phase(result: Any, task_phases: list[str]) -> str | None:
    for event in result.events:
        if event.event == "abort":
            return str(event.phase)
    if result.phases_entered:
        return str(result.phases_entered[-1])
    return task_phases[0] if task_phases else None


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def run_trial(
    task_path: str,
    plan: dict[str, Any],
    campaign: dict[str, Any],
    seed: int,
    log_dir: str | None = None,
    max_time: float | None = None,
) -> dict[str, Any]:
    """Execute trial `seed`; returns its outcome. `log_dir` keeps the run log there."""
    from contactplan.run import execute  # the emulator stack, imported in the worker

    started = time.perf_counter()
    outcome: dict[str, Any] = {
        "seed": seed,
        "success": False,
        "ended": "exception",
        "phase": None,
        "reason": "",
        "parameters": {},
    }
    scratch = None if log_dir is not None else tempfile.mkdtemp(prefix="contactplan-trial-")
    try:
        loaded = _loaded(task_path)
        trial = drawer(task_path, plan, campaign).draw(seed)
        outcome["parameters"] = {k: _finite(v) for k, v in trial.parameters.items()}
        f = trial.faults.as_dict()
        outcome["events"] = {k: f[k] for k in ("pushes", "patches", "contact_losses")}
        out_dir = Path(log_dir if log_dir is not None else scratch)  # type: ignore[arg-type]
        summary, result = execute(
            loaded, plan, out_dir, seed=seed, max_time=max_time, faults=trial.faults
        )
        phases = [p.name for p in loaded.task.phases]
        outcome.update(
            success=bool(summary.success),
            ended="safe_hold" if result.aborted else "completed",
            phase=None if summary.success else _failure_phase(result, phases),
            reason=summary.reason,
            phases_entered=list(summary.phases_entered),
            pelvis_tracking_rms=summary.pelvis_tracking_rms,
            estimator_rms=summary.estimator_rms,
            estimator_max=summary.estimator_max,
            sim_time_s=summary.sim_time_s,
            torque_clip_ratio=summary.torque_clip_ratio,
            obstacle_contacts=summary.obstacle_contacts,
            obstacle_force=max((c["peak_force"] for c in summary.obstacle_contacts),
                               default=0.0),
        )
        if not summary.success:
            from contactplan.analysis.summary import summarize

            stop = next((e.time for e in result.events if e.event == "abort"),
                        summary.sim_time_s)
            replay = summarize(out_dir / "run.mcap")
            outcome["signs"] = signs_before(replay["findings"], stop,
                                            unplanned=replay["unplanned_contacts"])
    except Exception as exc:  # reported, never raised: see the module docstring
        outcome["reason"] = f"exception: {type(exc).__name__}: {exc}"
        outcome["traceback"] = traceback.format_exc(limit=8)
    finally:
        if scratch is not None:
            shutil.rmtree(scratch, ignore_errors=True)
    outcome["wall_time_s"] = time.perf_counter() - started
    return outcome
