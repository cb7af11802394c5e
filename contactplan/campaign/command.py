"""`contactplan campaign`: plan once, run N randomized trials, report.

Also the faults of one trial for `contactplan run --seed`, so a failed trial re-runs alone
exactly as it ran in its campaign.
"""

from __future__ import annotations

import json
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import typer

from contactplan.campaign.draw import TrialDrawer
from contactplan.campaign.report import plot_outcomes, summarize, text_report
from contactplan.campaign.runner import run_local, run_ray, trial_seeds
from contactplan.emulator.faults import Faults
from contactplan.spec.campaign import load_campaign
from contactplan.spec.project import LoadedTask


def trial_faults(
    loaded: LoadedTask, plan: dict[str, Any], campaign: Path | None, seed: int,
    only: Sequence[str] = (),
) -> Faults:
    """The faults trial `seed` of a campaign (default randomization: `campaign` None) gets,
    with only the sections `only` when it is not empty."""
    spec = load_campaign(campaign, loaded, only)
    return TrialDrawer(spec, loaded, plan).draw(seed).faults


def _read_plan(loaded: LoadedTask, path: Path) -> dict[str, Any]:
    """A given plan.json, checked to be for this robot (exit 2 otherwise, like `run`)."""
    from contactplan.plan.planfile import PlanFileError, read_plan_for

    try:
        return read_plan_for(loaded, path)
    except PlanFileError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(code=2) from None


def _rerun_command(
    task: Path, campaign: Path | None, max_time: float | None, plan_file: Path | None,
    only: Sequence[str] = (),
) -> str:
    words = ["contactplan", "run", str(task), "--seed", "{seed}"]
    if campaign is not None:
        words += ["--campaign", str(campaign)]
    for section in only:
        words += ["--only", section]
    if plan_file is not None:
        words += ["--plan", str(plan_file)]
    if max_time is not None:
        words += ["--max-time", f"{max_time:g}"]
    return " ".join(w if w == "{seed}" else shlex.quote(w) for w in words)


def campaign_command(
    loaded: LoadedTask,
    task: Path,
    trials: int,
    seed: int,
    workers: int | None,
    ray_address: str | None,
    campaign: Path | None,
    out: Path,
    keep_logs: bool,
    as_json: bool,
    max_time: float | None,
    plan_file: Path | None = None,
    only: Sequence[str] = (),
) -> dict[str, Any]:
    """Run the campaign, write `out/campaign.json` and the plot; returns the summary.
    `only`: keep these sections of the campaign, switch the others off."""
    from contactplan.cli import _progress_bar, run_planner

    spec = load_campaign(campaign, loaded, only)
    seeds = trial_seeds(seed, trials)
    if plan_file is not None:
        plan = _read_plan(loaded, plan_file)
    else:
        plan, _ = run_planner(loaded, out, None, as_json, False)
    TrialDrawer(spec, loaded, plan).draw(seeds[0])  # bad names fail here, not in N workers
    parameters = spec.model_dump(mode="json", by_alias=True)
    logs = out / "trials" if keep_logs else None
    bar, update = _progress_bar("trials")
    args = (str(loaded.task_path), plan, parameters, seeds)
    if not as_json:
        where = f"Ray cluster {ray_address}" if ray_address else "local processes"
        typer.echo(f"running {trials} trials on {where}...", err=True)

    def work() -> list[dict[str, Any]]:
        if ray_address is not None:
            return run_ray(ray_address, *args, logs=logs, max_time=max_time, progress=update)
        return run_local(*args, workers=workers, logs=logs, max_time=max_time, progress=update)

    if bar is not None:
        with bar:
            outcomes = work()
    else:
        outcomes = work()
    summary = summarize(outcomes, parameters)
    out.mkdir(parents=True, exist_ok=True)
    plot = plot_outcomes(outcomes, out / "outcome_vs_parameters.png")
    summary["rerun"] = _rerun_command(task, campaign, max_time, plan_file, only)
    summary["plot"] = str(plot) if plot is not None else None
    if keep_logs:
        summary["logs"] = str(logs)
    document = dict(summary, outcomes=outcomes)
    (out / "campaign.json").write_text(json.dumps(document, indent=2) + "\n", encoding="utf-8")
    if as_json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        typer.echo(text_report(summary, summary["rerun"]))
        typer.echo(f"  report           {out / 'campaign.json'}")
        if plot is not None:
            typer.echo(f"  plot             {plot}")
        if keep_logs:
            typer.echo(f"  trial logs       {logs}/seed_<seed>/run.mcap")
    return summary
