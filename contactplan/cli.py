"""The `contactplan` command line.

Exit codes are a contract (docs/cli.md): 0 success, 1 the behaviour or plan failed, 2 bad
input. Bad input is reported as file:line:column: field path: message, never a traceback.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, TypeVar

import typer

from contactplan.spec.errors import SpecError

app = typer.Typer(
    name="contactplan",
    help="Declare a contact-rich whole-body behaviour in YAML; plan, run and replay it.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

T = TypeVar("T")
TaskArg = Annotated[Path, typer.Argument(help="task file (YAML)", show_default=False)]
OnlyOption = Annotated[list[str] | None, typer.Option(
    "--only", help="keep only this section of the campaign, switch the others off "
    "(repeatable): model, friction, placement, sensors, latency, push, slip or contact_loss",
    show_default=False)]


def _bad_input(exc: SpecError) -> typer.Exit:
    for problem in exc.problems:
        typer.echo(f"error: {problem}", err=True)
    return typer.Exit(code=2)


def guarded(work: Callable[[], T]) -> T:
    """Run a command's work; turn input problems into a clear message and exit status 2."""
    try:
        return work()
    except SpecError as exc:
        raise _bad_input(exc) from None
    except (typer.Exit, KeyboardInterrupt):
        raise
    except Exception as exc:  # an internal bug: say so briefly, keep the traceback opt-in
        if os.environ.get("CONTACTPLAN_DEBUG"):
            raise
        typer.echo(f"contactplan: internal error: {type(exc).__name__}: {exc} "
                   "(set CONTACTPLAN_DEBUG=1 for the traceback)", err=True)
        raise typer.Exit(code=3) from None


def _campaign_sections(loaded: Any, campaign_file: Path | None,
                       only: list[str] | None) -> list[str]:
    """The `--only` sections, checked against the campaign (exit 2 with the reason when one
    is unknown or off in it), before any planning or trial starts."""
    if not only:
        return []
    from contactplan.spec.campaign import SectionError, load_campaign

    def check() -> None:
        try:
            load_campaign(campaign_file, loaded, only)
        except SectionError as exc:
            typer.echo(f"error: --only: {exc}", err=True)
            raise typer.Exit(code=2) from None

    guarded(check)
    return list(only)


def _output_folder(out: Path) -> None:
    """Refuse an output path that exists but is not a folder, before any work is done."""
    if out.exists() and not out.is_dir():
        typer.echo(f"error: {out}: exists and is not a folder (-o/--out names an output "
                   "folder)", err=True)
        raise typer.Exit(code=2)


@app.command()
def check(task: TaskArg) -> None:
    """Validate a task with its robot and environment files; print a short summary."""
    from contactplan.spec.project import load_task

    loaded = guarded(lambda: load_task(task))
    t = loaded.task
    typer.echo(f"{loaded.task_path.name}: task '{t.name}' is valid")
    typer.echo(f"  robot       {loaded.robot.name} ({loaded.robot_path}), "
               f"{len(loaded.urdf.actuated)} joints")
    typer.echo(f"  environment {loaded.environment.name} ({loaded.environment_path}), "
               f"{len(loaded.environment.bodies)} bodies")
    for phase in t.phases:
        samples = 1
        for contact in phase.contacts:
            if contact.region is not None:
                samples *= contact.region.samples
        candidates = samples * len(phase.nominal)
        contacts = ", ".join(f"{k.point}@{k.surface}" for k in phase.contacts)
        typer.echo(f"  phase {phase.name:<20} {candidates:4d} candidates  {contacts}")
    typer.echo(f"  {len(t.transitions)} transitions")


@app.command()
def schema(
    kind: Annotated[
        str, typer.Argument(help="task, robot or environment")
    ] = "task",
) -> None:
    """Print the JSON Schema of a file kind (for editor completion and validation)."""
    from contactplan.spec.schema import json_schema

    try:
        document = json_schema(kind)
    except KeyError:
        typer.echo(f"error: unknown file kind '{kind}' (task, robot, environment)", err=True)
        raise typer.Exit(code=2) from None
    json.dump(document, sys.stdout, indent=2)
    sys.stdout.write("\n")


def _progress_bar(label: str):
    """A rich progress callback on a terminal; None (quiet) otherwise."""
    if not sys.stderr.isatty():
        return None, None
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    bar = Progress("[progress.description]{task.description}", BarColumn(),
                   MofNCompleteColumn(), TimeRemainingColumn(), transient=True)
    task_id = bar.add_task(label, total=None)

    def update(done: int, total: int) -> None:
        bar.update(task_id, completed=done, total=total)

    return bar, update


def _phase_table(reports) -> None:
    typer.echo(f"{'phase':<22}{'candidates':>11}{'feasible':>10}{'best cost':>12}{'solve s':>9}")
    for r in reports:
        best = f"{r.best_cost:.3g}" if r.best_cost is not None else "-"
        typer.echo(f"{r.name:<22}{r.candidates:>11}{r.feasible:>10}{best:>12}{r.solve_time:>9.2f}")


def run_planner(loaded, out: Path | None, workers: int | None, as_json: bool,
                render: bool) -> tuple[dict, Path]:
    """Plan (or reuse the cached plan) and write `out/plan.json`; exits 1 when infeasible."""
    import shutil

    from contactplan.plan.planfile import cached_plan_path, read_plan, write_plan
    from contactplan.plan.planner import InfeasiblePlanError, plan_task

    cache = cached_plan_path(loaded)
    if cache.is_file():
        document = read_plan(cache)
        if not as_json:
            typer.echo(f"reusing cached plan {cache}", err=True)
    else:
        bar, update = _progress_bar("planning")
        try:
            if bar is not None:
                with bar:
                    document, reports = plan_task(loaded, workers, update)
            else:
                document, reports = plan_task(loaded, workers, None)
        except InfeasiblePlanError as exc:
            if out is not None:
                write_plan(exc.document, out / "plan.json")
            if as_json:
                json.dump({"feasible": False, "diagnosis": str(exc),
                           "phases": [r.__dict__ for r in exc.reports]}, sys.stdout, indent=2)
                sys.stdout.write("\n")
            else:
                _phase_table(exc.reports)
            typer.echo(f"error: no feasible plan: {exc}", err=True)
            raise typer.Exit(code=1) from None
        write_plan(document, cache)
        if not as_json:
            _phase_table(reports)
    if not as_json:
        warn_colliding_moves(document, collision_margins(loaded))
    target = (out / "plan.json") if out is not None else cache
    if target != cache:
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(cache, target)
    if render:
        from contactplan.analysis.snapshots import render_plan

        render_plan(document, loaded.urdf_path, loaded.environment, target.parent,
                    loaded.task.view)
    return document, target


@app.command()
def plan(
    task: TaskArg,
    out: Annotated[Path, typer.Option("-o", "--out", help="output directory")] = Path("out"),
    workers: Annotated[
        int | None, typer.Option("--workers", "-j", help="processes (default: all cores)")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    render: Annotated[bool, typer.Option(help="render the chosen poses to PNG")] = True,
) -> None:
    """Plan the task offline: candidate poses per phase and the best pose sequence."""
    from contactplan.spec.project import load_task

    loaded = guarded(lambda: load_task(task))
    _output_folder(out)
    document, target = guarded(lambda: run_planner(loaded, out, workers, as_json, render))
    summary = plan_summary(document, collision_margins(loaded))
    if as_json:
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        typer.echo(f"plan: {target}  total cost {document['total_cost']:.4g}")
        typer.echo("sequence: " + " -> ".join(document["sequence"]))


@app.command()
def run(
    task: TaskArg,
    out: Annotated[Path, typer.Option("-o", "--out", help="output directory")] = Path("out"),
    plan_file: Annotated[
        Path | None, typer.Option("--plan", help="use this plan.json instead of planning")
    ] = None,
    inputs: Annotated[
        Path | None, typer.Option("--inputs", help="timed operator inputs (YAML)")
    ] = None,
    gui: Annotated[bool, typer.Option("--gui", help="show the PyBullet window")] = False,
    seed: Annotated[int | None, typer.Option(
        "--seed", help="run trial SEED of a campaign: the emulator gets that trial's faults "
        "(default randomization, or --campaign FILE); without it the nominal run")] = None,
    campaign_file: Annotated[
        Path | None, typer.Option("--campaign", help="campaign file for --seed (YAML)")
    ] = None,
    only: OnlyOption = None,
    workers: Annotated[
        int | None, typer.Option("--workers", "-j", help="planning processes (default: all cores)")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    max_time: Annotated[
        float | None, typer.Option("--max-time", help="stop after this simulated time (s)")
    ] = None,
) -> None:
    """Plan (or reuse the plan), execute on the emulator, log to run.mcap, judge success."""
    from contactplan.plan.planfile import PlanFileError, read_plan_for
    from contactplan.run import execute
    from contactplan.spec.project import load_task

    if (campaign_file is not None or only) and seed is None:
        option = "--campaign" if campaign_file is not None else "--only"
        typer.echo(f"error: {option} needs --seed (which trial to run)", err=True)
        raise typer.Exit(code=2)
    loaded = guarded(lambda: load_task(task))
    sections = _campaign_sections(loaded, campaign_file, only)
    _output_folder(out)
    if plan_file is not None:
        try:
            document = read_plan_for(loaded, plan_file)
        except PlanFileError as exc:
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(code=2) from None
    else:
        document, _ = guarded(lambda: run_planner(loaded, out, workers, True, False))
    if not as_json:
        warn_colliding_moves(document, collision_margins(loaded))
        typer.echo("executing on the emulator (headless)..." if not gui else "executing...",
                   err=True)
    faults = None
    if seed is not None:  # the same faults the campaign's trial `seed` had
        from contactplan.campaign.command import trial_faults

        faults = guarded(lambda: trial_faults(loaded, document, campaign_file, seed, sections))
    summary, _ = guarded(lambda: execute(loaded, document, out, gui=gui, seed=seed or 0,
                                         inputs_path=inputs, max_time=max_time,
                                         faults=faults))
    if as_json:
        json.dump(summary.as_dict(), sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        verdict = "SUCCESS" if summary.success else "FAILED"
        typer.echo(f"{verdict}: {summary.reason}")
        typer.echo(f"  phases entered   {' -> '.join(summary.phases_entered)}")
        for phase, duration in summary.phase_durations.items():
            typer.echo(f"    {phase:<22} {duration:6.1f} s")
        typer.echo(f"  pelvis tracking  {summary.pelvis_tracking_rms * 100:.1f} cm RMS")
        typer.echo(f"  estimator error  {summary.estimator_rms * 100:.1f} cm RMS, "
                   f"{summary.estimator_max * 100:.1f} cm max")
        touched = "; ".join(f"{c['link']} on {c['body']} {c['duration_s']:.1f} s from "
                            f"{c['first_s']:.1f} s, up to {c['peak_force']:.0f} N"
                            for c in summary.obstacle_contacts)
        typer.echo(f"  obstacles        {touched or 'none touched'}")
        typer.echo(f"  simulated {summary.sim_time_s:.1f} s in {summary.wall_time_s:.1f} s "
                   f"(real-time factor {summary.real_time_factor:.1f})")
        typer.echo(f"  log              {out / 'run.mcap'}")
    raise typer.Exit(code=0 if summary.success else 1)


@app.command()
def campaign(
    task: TaskArg,
    trials: Annotated[int, typer.Option("--trials", "-n", min=1, help="number of trials")],
    seed: Annotated[int, typer.Option("--seed", min=0, help="first trial seed")] = 0,
    workers: Annotated[
        int | None, typer.Option("--workers", "-j", help="local processes (default: all cores)")
    ] = None,
    ray_address: Annotated[
        str | None, typer.Option("--ray", help="run on this Ray cluster ('auto', 'local', ...)")
    ] = None,
    campaign_file: Annotated[
        Path | None, typer.Option("--campaign", help="campaign file (default randomization)")
    ] = None,
    out: Annotated[
        Path, typer.Option("-o", "--out", help="output directory")
    ] = Path("out/campaign"),
    keep_logs: Annotated[bool, typer.Option("--keep-logs", help="keep each trial's log")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    max_time: Annotated[
        float | None, typer.Option("--max-time", help="stop each trial after this sim time (s)")
    ] = None,
    require: Annotated[
        float, typer.Option("--require", help="exit 1 if the success rate is below this")
    ] = 0.0,
    plan_file: Annotated[
        Path | None, typer.Option("--plan", help="use this plan.json instead of planning")
    ] = None,
    only: OnlyOption = None,
) -> None:
    """Plan once, execute N randomized trials (model, environment, sensor, latency errors
    and events), report the success rate and every failure's seed."""
    from contactplan.campaign.command import campaign_command
    from contactplan.spec.project import load_task

    loaded = guarded(lambda: load_task(task))
    sections = _campaign_sections(loaded, campaign_file, only)
    _output_folder(out)
    summary = guarded(lambda: campaign_command(
        loaded, task, trials, seed, workers, ray_address, campaign_file, out, keep_logs,
        as_json, max_time, plan_file, sections))
    raise typer.Exit(code=0 if summary["success_rate"] >= require else 1)


@app.command()
def replay(
    run_log: Annotated[Path, typer.Argument(help="run log (run.mcap)", show_default=False)],
    out: Annotated[
        Path | None,
        typer.Option("-o", "--out", help="folder for the figures (default: the log's folder)"),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the summary as JSON")] = False,
    repair: Annotated[
        Path | None, typer.Option("--repair", help="also write a finished, indexed copy")
    ] = None,
) -> None:
    """Summary and figures (PNG) of a run log: what happened, and where it went wrong."""
    from contactplan.analysis.replay import replay as replay_log

    raise typer.Exit(code=guarded(lambda: replay_log(run_log, out, as_json, repair)))


@app.command()
def estimate(
    run_logs: Annotated[list[Path], typer.Argument(
        help="run log(s) (run.mcap); several, e.g. a campaign's trials, get one row each",
        show_default=False)],
    settings: Annotated[
        list[str] | None,
        typer.Option("--set", help="estimator setting to change, key=value (repeatable), "
                     "e.g. --set reference_force_fraction=0.5"),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="print the result as JSON")] = False,
    plot_path: Annotated[
        Path | None, typer.Option("--plot", help="also draw the errors over time to this PNG "
                                  "(one log)")
    ] = None,
    workers: Annotated[
        int | None, typer.Option("-j", "--workers", help="processes for several logs "
                                 "(default: all cores)")
    ] = None,
) -> None:
    """Re-run the pelvis estimator on a run's logged sensors with other settings; its error
    against the logged truth (open loop: minutes of simulation in seconds)."""
    from contactplan.analysis.reestimate import (
        Reestimate,
        parse_settings,
        plot,
        reestimate_many,
        report,
        report_many,
    )
    from contactplan.analysis.rundata import NotARunLog

    if plot_path is not None and len(run_logs) > 1:
        typer.echo("error: --plot draws one log; give one run log with it", err=True)
        raise typer.Exit(code=2)

    def work() -> list[Reestimate]:
        try:
            overrides.update(parse_settings(settings or []))
            return reestimate_many(run_logs, overrides, workers)
        except (NotARunLog, ValueError) as exc:  # a bad log or setting: the user's to fix
            typer.echo(f"error: {exc}", err=True)
            raise typer.Exit(code=2) from None

    overrides: dict[str, object] = {}
    results = guarded(work)
    if plot_path is not None:
        written = guarded(lambda: plot(results[0], plot_path))
        typer.echo(f"figure {written}", err=True)
    if as_json:
        documents = [dict(r.as_dict(), log=str(p)) for p, r in zip(run_logs, results,
                                                                    strict=True)]
        typer.echo(json.dumps(documents[0] if len(documents) == 1 else documents, indent=2))
    else:
        lines = report(results[0], overrides) if len(results) == 1 else report_many(
            results, run_logs, overrides)
        for line in lines:
            typer.echo(line)


@app.command()
def edit(
    task: TaskArg,
    phase: Annotated[str, typer.Option("--phase", help="phase whose nominal pose to edit")],
    nominal: Annotated[int, typer.Option("--nominal", help="which of its nominal poses")] = 0,
    port: Annotated[int, typer.Option("--port", help="port on 127.0.0.1")] = 8080,
) -> None:
    """Edit a phase's nominal pose in the browser (a local page on 127.0.0.1)."""
    import time

    from contactplan.spec.project import load_task

    try:
        from contactplan.edit.server import EditorApp
        from contactplan.edit.session import EditSession
    except ImportError as exc:
        typer.echo(f"error: the editor needs the optional packages of contactplan[edit] "
                   f"({exc.name} is missing)", err=True)
        raise typer.Exit(code=1) from None
    loaded = guarded(lambda: load_task(task))
    session = guarded(lambda: EditSession(loaded, phase, nominal))
    editor = guarded(lambda: EditorApp(session, port=port,
                                       on_save=lambda message: typer.echo(message)))
    typer.echo(f"editing phase '{phase}' of {loaded.task_path} (Ctrl-C to stop)", err=True)
    typer.echo(f"open {editor.url}")
    sys.stdout.flush()
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        editor.stop()


def collision_margins(loaded: Any) -> dict[str, float]:
    """Each phase's collision margin [m] (0 without a collision cost)."""
    return {p.name: (p.costs.collision.margin if p.costs.collision is not None
                     and p.costs.collision.weight > 0 else 0.0) for p in loaded.task.phases}


def plan_summary(document: dict, margins: dict[str, float] | None = None) -> dict:
    """The machine-readable summary of a plan."""
    phases = []
    for phase in document["phases"]:
        feasible = [c for c in phase["candidates"] if c["feasible"]]
        phases.append({
            "name": phase["name"],
            "candidates": len(phase["candidates"]),
            "feasible": len(feasible),
            "best_cost": min((c["pose_cost"] for c in feasible), default=None),
            "solve_time": sum(c["solve_time"] for c in phase["candidates"]),
        })
    from contactplan.plan.planfile import (
        close_to_obstacles,
        colliding_moves,
        colliding_swings,
        unreachable_swings,
    )

    strip = ("clearance_q",)  # a configuration: in the plan file, not the summary
    return {"task": document["task"], "sequence": document["sequence"],
            "total_cost": document["total_cost"], "phases": phases,
            "planning_time": document.get("planning_time"),
            "colliding_moves": colliding_moves(document),
            "unreachable_swings": [{k: v for k, v in s.items() if k not in strip}
                                   for s in unreachable_swings(document)],
            "colliding_swings": [{k: v for k, v in s.items() if k not in strip}
                                 for s in colliding_swings(document)],
            "close_to_obstacles": close_to_obstacles(document, margins or {})}


def warn_colliding_moves(document: dict, margins: dict[str, float] | None = None) -> None:
    """Say on stderr which moves of the chosen sequence the planner could not make clear,
    which swings the limb cannot follow, and which poses end close to an obstacle."""
    from contactplan.plan.planfile import (
        close_to_obstacles,
        colliding_moves,
        colliding_swings,
        unreachable_swings,
    )

    for pose in close_to_obstacles(document, margins or {}):
        where = f" ({pose['pair']})" if pose["pair"] else ""
        typer.echo(f"warning: the pose {pose['pose']} keeps only {100 * pose['clearance']:.1f} "
                   f"cm from an obstacle{where}, inside half its phase's {100 * pose['margin']:.0f}"
                   " cm collision margin; a body a few centimetres off its plan touches it",
                   err=True)

    for swing in unreachable_swings(document):
        limits = ", ".join(swing["joints_at_limit"])
        why = f" ({limits} at a limit)" if limits else ""
        typer.echo(f"warning: the swing of {swing['swing']} ({swing['from']} -> {swing['to']}) "
                   f"cannot follow its arc: the limb stays {100 * swing['reach_error']:.1f} cm "
                   f"from it {100 * swing['at']:.0f} % of the way{why}; the foot will come down "
                   "early and land short (lower the clearance, or choose a landing the limb "
                   "reaches with its joints off their limits)", err=True)

    for swing in colliding_swings(document):
        where = f" ({swing['clearance_pair']})" if swing["clearance_pair"] else ""
        typer.echo(f"warning: the swing of {swing['swing']} ({swing['from']} -> {swing['to']}) "
                   f"passes {-100 * swing['clearance']:.1f} cm into the environment (exact "
                   f"geometry){where} {100 * swing['clearance_at']:.0f} % of the way, the body "
                   "still on its support pose; the limb's own clearance at lift-off and landing: "
                   f"{100 * swing['clearance_ends']:.1f} cm", err=True)

    for move in colliding_moves(document):
        where = f" ({move['pair']})" if move["pair"] else ""
        ends = "" if move["ends"] is None else f"; its deeper end pose: {100 * move['ends']:.1f} cm"
        model = ("exact geometry" if move.get("geometry") == "exact"
                 else "the planner's collision spheres")
        typer.echo(f"warning: the move {move['from']} -> {move['to']} ({move['move']}) passes "
                   f"{-100 * move['clearance']:.1f} cm into the environment ({model}){where}"
                   f"{ends}", err=True)


def main() -> None:  # pragma: no cover - console entry point
    app()
