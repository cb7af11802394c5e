"""`contactplan schema`, the generated field reference and the documented examples.

The JSON Schemas must be valid draft 2020-12 schemas that accept the repository's valid files
and reject a misspelt key; the committed reference page must be exactly the generator's
output; every task under docs/examples must pass `contactplan check`, and the tutorial's
YAML and Table I in docs/task-spec.md must match the example files and the model defaults.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml
from typer.testing import CliRunner

from contactplan.cli import app
from contactplan.spec.reference_doc import reference_markdown
from contactplan.spec.task import ControllerTasksSpec

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
EXAMPLES = sorted((DOCS / "examples").glob("*.yaml"))
VALID = {
    "task": [ROOT / "tests/data/squat_task.yaml", DOCS / "examples/chair_stand.yaml"],
    "robot": [ROOT / "robots/atlas/robot.yaml"],
    "environment": [ROOT / "tests/data/flat_ground.yaml", DOCS / "examples/chair.yaml"],
}


def run_cli(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, list(args))
    assert result.exception is None or isinstance(result.exception, SystemExit)
    return result.exit_code, result.stdout, result.stderr


def schema_of(kind: str) -> dict:
    code, out, err = run_cli("schema", kind)
    assert code == 0, err
    return json.loads(out)


@pytest.mark.parametrize("kind", ["task", "robot", "environment"])
def test_schema_is_a_valid_json_schema(kind: str) -> None:
    schema = schema_of(kind)
    jsonschema.Draft202012Validator.check_schema(schema)
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert schema["additionalProperties"] is False


@pytest.mark.parametrize("kind", ["task", "robot", "environment"])
def test_schema_accepts_the_valid_files(kind: str) -> None:
    schema = schema_of(kind)
    for path in VALID[kind]:
        jsonschema.validate(yaml.safe_load(path.read_text()), schema)


def test_schema_without_a_kind_is_the_task_schema() -> None:
    code, out, _ = run_cli("schema")
    assert code == 0
    assert json.loads(out) == schema_of("task")


def _squat() -> dict:
    return yaml.safe_load((ROOT / "tests/data/squat_task.yaml").read_text())


def test_task_schema_rejects_a_misspelt_key() -> None:
    data = _squat()
    costs = data["phases"][1]["costs"]
    costs["orientaton"] = costs.pop("orientation")
    with pytest.raises(jsonschema.ValidationError, match="'orientaton' was unexpected"):
        jsonschema.validate(data, schema_of("task"))


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["phases"][1]["contacts"][1]["region"].update(samples=0), "minimum"),
        (lambda d: d["phases"][1]["costs"]["keep_out"][0].update(weight=-1.0), "minimum"),
        (lambda d: d["transitions"][0]["motions"][0].update(touchdown="gentle"), ""),
        (lambda d: d["phases"][0].pop("contacts"), "'contacts' is a required property"),
        (lambda d: d.update(phases=[]), "should be non-empty"),
    ],
    ids=["zero samples", "negative weight", "bad enum", "missing field", "no phases"],
)
def test_task_schema_carries_bounds_and_required_fields(edit, message: str) -> None:
    """Bounds must reach the schema (editors check them), not only the Python validators."""
    data = _squat()
    edit(data)
    with pytest.raises(jsonschema.ValidationError) as info:
        jsonschema.validate(data, schema_of("task"))
    assert message in str(info.value) or message == ""


def test_schema_also_works_for_draft_7_validators() -> None:
    """The VS Code YAML extension validates as draft 7 (docs/editor-setup.md)."""
    schema = schema_of("task")
    del schema["$schema"]
    validator = jsonschema.Draft7Validator(schema)
    assert not list(validator.iter_errors(_squat()))
    data = _squat()
    data["phases"][0]["name_"] = "x"
    assert list(validator.iter_errors(data))


def test_unknown_schema_kind_exits_2() -> None:
    code, out, err = run_cli("schema", "chair")
    assert code == 2
    assert out == ""
    assert "unknown file kind 'chair'" in err and "Traceback" not in err


# --- the field reference -------------------------------------------------------------------


def test_committed_reference_is_the_generated_one() -> None:
    committed = (DOCS / "task-spec-reference.md").read_text(encoding="utf-8")
    assert committed == reference_markdown(), (
        "docs/task-spec-reference.md is out of date: run python tools/gen_spec_docs.py"
    )


def test_generator_check_mode_agrees() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "tools/gen_spec_docs.py"), "--check"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert result.returncode == 0, result.stderr


def _sections(text: str) -> dict[str, str]:
    parts = re.split(r"^### (\w+)\n", text, flags=re.M)
    return dict(zip(parts[1::2], parts[2::2], strict=True))


@pytest.mark.parametrize("kind", ["task", "robot", "environment"])
def test_reference_lists_every_model_and_field_of_the_schema(kind: str) -> None:
    """Oracle: the JSON Schema's own list of models and properties."""
    sections = _sections(reference_markdown())
    schema = schema_of(kind)
    models = dict(schema.get("$defs", {}))
    models[schema["title"]] = schema
    for name, definition in models.items():
        assert name in sections, f"no section for {name}"
        for field in definition.get("properties", {}):
            assert f"| `{field}` |" in sections[name], f"{name}.{field} missing"


def test_reference_shows_types_bounds_and_defaults() -> None:
    sections = _sections(reference_markdown())
    rows = {
        "RegionSampling": "| `samples` | integer | > 0 | `1` | number of sampled locations |",
        "TorqueLimitPolicySpec": "| `raise` | mapping string → number | values > 0 | `{}` |",
        "ContactSpec": "| `kind` | `point` or `planar` |  | `point` |",
        "RobotSpec": "| `soft_touchdown_kf` | number | > 0, < 1 |",
        "TaskSpec": "| `phases` | list of [PhaseSpec](#phasespec) | at least 1 item | *required* |",
        "EnvironmentSpec": "| `ground` | [GroundSpec](#groundspec) or null |  | all defaults |",
        "ControllerTasksSpec": "| `joints` | [TaskGainSpec](#taskgainspec) |  | "
        "`{weight: 0.05, kp: 2, kd: 0.9}` |",
    }
    for model, row in rows.items():
        assert row in sections[model], f"{model}: {row!r}"


def test_reference_links_resolve() -> None:
    text = reference_markdown()
    anchors = {name.lower() for name in re.findall(r"^### (\w+)$", text, flags=re.M)}
    links = set(re.findall(r"\]\(#([\w-]+)\)", text))
    assert links and links <= anchors


# --- the guide and its examples ------------------------------------------------------------


def _example_tasks() -> list[Path]:
    return [p for p in EXAMPLES if "phases" in (yaml.safe_load(p.read_text()) or {})]


def test_docs_examples_include_a_task() -> None:
    assert _example_tasks()


@pytest.mark.parametrize("task", _example_tasks(), ids=lambda p: p.name)
def test_docs_example_task_passes_check(task: Path) -> None:
    code, out, err = run_cli("check", str(task))
    assert code == 0, err
    assert f"task '{yaml.safe_load(task.read_text())['name']}' is valid" in out


def test_tutorial_yaml_matches_the_example_files() -> None:
    """Every YAML line the tutorial shows is a line of the example file it comes from."""
    guide = (DOCS / "task-spec.md").read_text()
    tutorial = guide.split("## Tutorial", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```yaml\n(.*?)```", tutorial, flags=re.S)
    assert len(blocks) >= 4
    target: Path | None = None
    for block in blocks:
        first = block.splitlines()[0]
        if first.startswith("# docs/examples/"):
            target = ROOT / first[2:].strip()
        assert target is not None and target.is_file(), first
        lines = {line.rstrip() for line in target.read_text().splitlines()}
        for line in block.splitlines():
            if line.strip() and not line.lstrip().startswith("#"):
                assert line.rstrip() in lines, f"{target.name} has no line {line!r}"


def test_table_one_in_the_guide_is_the_default() -> None:
    guide = (DOCS / "task-spec.md").read_text()
    defaults = ControllerTasksSpec()
    rows = re.findall(r"^\| (\w+) \| ([\d.]+) \| ([\d.]+) \| ([\d.]+) \|$", guide, flags=re.M)
    table = {name: tuple(map(float, values)) for name, *values in rows}
    assert set(table) == set(ControllerTasksSpec.model_fields)
    for name, values in table.items():
        gains = getattr(defaults, name)
        assert values == (gains.weight, gains.kp, gains.kd), name
