"""The `contactplan` command line.

Exit codes are a contract (docs/cli.md): 0 success, 1 the behaviour or plan failed, 2 bad
input. Bad input is reported as file:line:column: field path: message, never a traceback.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, TypeVar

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


def main() -> None:  # pragma: no cover - console entry point
    app()
