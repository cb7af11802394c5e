"""Bad task, robot and environment files through the real `contactplan check` command.

Every bad input must give exit status 2 and an error line `file:line:column: field.path:
message`, never a traceback. Each case copies the valid test task (tests/data) and the Atlas
robot folder into a temporary directory, breaks one thing by editing the text, and checks the
file, the line (found by searching the edited text, not hard-coded), the field path, the
message and the did-you-mean suggestion of the reported problem.
"""

from __future__ import annotations

import re
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from typer.testing import CliRunner

from contactplan.cli import app
from contactplan.spec.project import load_task

ROOT = Path(__file__).resolve().parents[1]
TASK = "squat_task.yaml"
ENV = "flat_ground.yaml"
ROBOT = "atlas/robot.yaml"

ERROR_LINE = re.compile(
    r"^error: (?P<file>[^:]+?)(?::(?P<line>\d+)(?::(?P<column>\d+))?)?: (?P<path>\S+): "
    r"(?P<message>.*)$"
)


@dataclass
class Reported:
    """One parsed error line of `contactplan check`."""

    file: str
    line: int | None
    column: int | None
    path: str
    message: str


@pytest.fixture()
def project(tmp_path: Path) -> Path:
    """A private copy of the valid task, its environment and the robot folder."""
    for name in (TASK, ENV):
        shutil.copy(ROOT / "tests" / "data" / name, tmp_path / name)
    shutil.copytree(ROOT / "robots" / "atlas", tmp_path / "atlas")
    task = tmp_path / TASK
    text = task.read_text()
    assert "robot: ../../robots/atlas/robot.yaml" in text
    task.write_text(text.replace("robot: ../../robots/atlas/robot.yaml", "robot: atlas/robot.yaml"))
    return tmp_path


def edit(path: Path, old: str, new: str) -> None:
    """Replace the one occurrence of `old` in a file (fails loudly if the fixture changed)."""
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times in {path.name}"
    path.write_text(text.replace(old, new))


def line_of(path: Path, needle: str) -> int:
    """1-based line of the one line of a file that contains `needle`."""
    hits = [i for i, line in enumerate(path.read_text().splitlines(), 1) if needle in line]
    assert len(hits) == 1, f"{needle!r} is on lines {hits} of {path.name}"
    return hits[0]


def check(task: Path) -> tuple[int, str, list[Reported]]:
    """Run `contactplan check TASK` in-process; its exit code, output and error lines."""
    result = CliRunner().invoke(app, ["check", str(task)])
    assert result.exception is None or isinstance(result.exception, SystemExit), (
        f"uncaught {result.exception!r}"
    )
    reported = []
    for text in result.output.splitlines():
        match = ERROR_LINE.match(text)
        if match:
            line, column = match["line"], match["column"]
            reported.append(
                Reported(
                    match["file"],
                    int(line) if line else None,
                    int(column) if column else None,
                    match["path"],
                    match["message"],
                )
            )
    return result.exit_code, result.output, reported


def expect_problem(
    project: Path,
    file: str,
    path: str,
    message: str,
    line: int | None,
    suggestion: str | None = None,
    column: int | None = None,
) -> Reported:
    """`check` fails cleanly and reports this problem among its errors."""
    code, output, reported = check(project / TASK)
    assert code == 2, output
    assert "Traceback" not in output
    assert reported, f"no error line in: {output}"
    assert all(r.message for r in reported)
    matching = [r for r in reported if r.path == path]
    assert matching, f"no problem at {path!r} in:\n{output}"
    problem = matching[0]
    assert Path(problem.file) == (project / file).resolve() or Path(problem.file) == project / file
    assert problem.line == line, output
    if column is not None:
        assert problem.column == column, output
    assert message in problem.message, output
    if suggestion is None:
        assert "did you mean" not in problem.message, output
    else:
        assert f"(did you mean '{suggestion}'?)" in problem.message, output
    return problem


@dataclass
class Case:
    """Break one file by a text edit; expect one problem at a field path."""

    id: str
    file: str
    old: str
    new: str
    path: str
    message: str
    at: str  # text on the line the problem must point to (searched after the edit)
    suggestion: str | None = None


FOOT_ON_STEP_COSTS = "      orientation: {utorso: 10.0, pelvis: 10.0}\n      keep_out:"
STAND_COSTS = "      orientation: {utorso: 10.0, pelvis: 10.0}\n  - name: foot_on_step"
STAND_L_FOOT = (
    "      - {point: l_foot, surface: ground.top, kind: planar, at: [0.0, 0.12], yaw: 0.0}\n"
    "      - {point: r_foot, surface: ground.top"
)
STEP_CONTACT = "      - point: r_foot\n        surface: step.top\n"

CASES = [
    Case(
        "misspelt key",
        TASK,
        FOOT_ON_STEP_COSTS,
        FOOT_ON_STEP_COSTS.replace("orientation:", "orientaton:"),
        "phases[1].costs.orientaton",
        "unknown field",
        "orientaton:",
        "orientation",
    ),
    Case(
        "misspelt top-level key",
        TASK,
        "\ntransitions:\n",
        "\ntransitons:\n",
        "transitons",
        "unknown field",
        "transitons:",
        "transitions",
    ),
    Case(
        "misspelt key in a motion",
        TASK,
        "clearance: 0.05",
        "clearence: 0.05",
        "transitions[0].motions[0].clearence",
        "unknown field",
        "clearence",
        "clearance",
    ),
    Case(
        "misspelt key in the robot file",
        ROBOT,
        "base_link: pelvis",
        "base_lnk: pelvis",
        "base_lnk",
        "unknown field",
        "base_lnk",
        "base_link",
    ),
    Case(
        "misspelt key in the environment file",
        ENV,
        "ground: {height: 0.0, friction: 0.8}",
        "ground: {height: 0.0, frction: 0.8}",
        "ground.frction",
        "unknown field",
        "frction",
        "friction",
    ),
    Case(
        "misspelt phase in a transition",
        TASK,
        "to: foot_on_step",
        "to: foot_on_stpe",
        "transitions[0].to",
        "unknown phase 'foot_on_stpe'",
        "foot_on_stpe",
        "foot_on_step",
    ),
    Case(
        "misspelt phase in like",
        TASK,
        "      - base: {position: [0.02, 0.0, 0.88]}",
        "      - like: stnad\n        base: {position: [0.02, 0.0, 0.88]}",
        "phases[1].nominal[0].like",
        "unknown earlier phase 'stnad'",
        "like: stnad",
        "stand",
    ),
    Case(
        "unknown robot point",
        TASK,
        "{point: r_knee,",
        "{point: r_kne,",
        "phases[1].costs.keep_out[0].point",
        "unknown robot point 'r_kne'",
        "r_kne",
        "r_knee",
    ),
    Case(
        "unknown swing foot",
        TASK,
        "{swing: r_foot,",
        "{swing: r_fot,",
        "transitions[0].motions[0].swing",
        "unknown foot or point 'r_fot'",
        "r_fot",
        "r_foot",
    ),
    Case(
        "unknown robot frame in the robot file",
        ROBOT,
        "pelvis_bottom: pelvis_bottom",
        "pelvis_bottom: pelvis_botom",
        "points.pelvis_bottom",
        "unknown URDF frame",
        "pelvis_botom",
        "pelvis_bottom",
    ),
    Case(
        "unknown surface",
        TASK,
        STEP_CONTACT,
        STEP_CONTACT.replace("step.top", "step.tpo"),
        "phases[1].contacts[1].surface",
        "unknown surface 'step.tpo'",
        "step.tpo",
        "step.top",
    ),
    Case(
        "unknown region",
        TASK,
        "{name: step_area,",
        "{name: step_aera,",
        "phases[1].contacts[1].region.name",
        "unknown region 'step_aera'",
        "step_aera",
        "step_area",
    ),
    Case(
        "environment region outside its surface",
        ENV,
        "center: [0.0, 0.0], size: [0.1, 0.1]",
        "center: [0.3, 0.0], size: [0.1, 0.1]",
        "regions.step_area",
        "lies outside its surface along u",
        "step_area:",
    ),
    Case(
        "inline region outside its surface",
        TASK,
        "{name: step_area, samples: 4, skip: 1}",
        "{center: [0.0, 0.28], size: [0.1, 0.1], samples: 4}",
        "phases[1].contacts[1].region",
        "lies outside its surface along v",
        "region:",
    ),
    Case(
        "fixed location outside its surface",
        TASK,
        "        region: {name: step_area, samples: 4, skip: 1}\n",
        "        at: [0.25, 0.0]\n",
        "phases[1].contacts[1].at",
        "lies outside its surface along u",
        "at: [0.25",
    ),
    Case(
        "zero sample count",
        TASK,
        "samples: 4",
        "samples: 0",
        "phases[1].contacts[1].region.samples",
        "greater than 0",
        "samples: 0",
    ),
    Case(
        "negative sample count",
        TASK,
        "samples: 4",
        "samples: -3",
        "phases[1].contacts[1].region.samples",
        "greater than 0",
        "samples: -3",
    ),
    Case(
        "negative hinge weight",
        TASK,
        "weight: 100.0",
        "weight: -1.0",
        "phases[1].costs.keep_out[0].weight",
        "greater than or equal to 0",
        "weight: -1.0",
    ),
    Case(
        "negative orientation weight",
        TASK,
        STAND_COSTS,
        STAND_COSTS.replace("utorso: 10.0", "utorso: -10.0"),
        "phases[0].costs.orientation.utorso",
        "greater than or equal to 0",
        "utorso: -10.0",
    ),
    Case(
        "zero friction",
        TASK,
        STAND_L_FOOT,
        STAND_L_FOOT.replace("yaw: 0.0}", "yaw: 0.0, mu: 0}", 1),
        "phases[0].contacts[0].mu",
        "greater than 0",
        "mu: 0",
    ),
    Case(
        "negative friction",
        TASK,
        STAND_L_FOOT,
        STAND_L_FOOT.replace("yaw: 0.0}", "yaw: 0.0, mu: -0.5}", 1),
        "phases[0].contacts[0].mu",
        "greater than 0",
        "mu: -0.5",
    ),
    Case(
        "NaN",
        TASK,
        "max: 0.6",
        "max: .nan",
        "phases[1].costs.keep_out[0].max",
        "finite number",
        "max: .nan",
    ),
    Case(
        "infinity in a vector",
        TASK,
        "position: [-0.03, 0.0, 0.92]",
        "position: [-0.03, 0.0, .inf]",
        "phases[0].nominal[0].base.position[2]",
        "finite number",
        ".inf",
    ),
    Case(
        "string for a number",
        TASK,
        "clearance: 0.05",
        "clearance: high",
        "transitions[0].motions[0].clearance",
        "valid number",
        "clearance: high",
    ),
    Case(
        "boolean for a number",
        TASK,
        "max: 0.6",
        "max: yes",
        "phases[1].costs.keep_out[0].max",
        "got the boolean 'true'",
        "max: yes",
    ),
    Case(
        "wrong type of a motion key",
        TASK,
        "{swing: r_foot,",
        "{swing: 5,",
        "transitions[0].motions[0].swing",
        "valid string",
        "swing: 5",
    ),
    Case(
        "bad enum value",
        TASK,
        "touchdown: soft",
        "touchdown: gentle",
        "transitions[0].motions[0].touchdown",
        "'soft' or 'hard'",
        "gentle",
    ),
    Case(
        "vector of the wrong length",
        TASK,
        "at: [0.0, -0.12]",
        "at: [0.0, -0.12, 0.0]",
        "phases[0].contacts[1].at",
        "at most 2 items",
        "at: [0.0, -0.12, 0.0]",
    ),
    Case(
        "motion without a kind",
        TASK,
        "{swing: r_foot,",
        "{swng: r_foot,",
        "transitions[0].motions[0]",
        "a motion needs one of the keys",
        "swng",
    ),
    Case(
        "missing required field",
        TASK,
        STEP_CONTACT,
        "      - point: r_foot\n",
        "phases[1].contacts[1].surface",
        "required field is missing",
        "- point: r_foot",
    ),
    Case(
        "missing aliased required field",
        TASK,
        "  - from: stand\n    to: foot_on_step\n",
        "  - to: foot_on_step\n",
        "transitions[0].from",
        "required field is missing",
        "- to: foot_on_step",
    ),
    Case(
        "first nominal pose without a base",
        TASK,
        "      - base: {position: [-0.03, 0.0, 0.92]}\n        joints: {l_leg_hpy",
        "      - joints: {l_leg_hpy",
        "phases[0].nominal[0]",
        "needs a 'base' pose",
        "- joints: {l_leg_hpy",
    ),
    Case(
        "invalid name",
        TASK,
        "name: squat_on_step",
        "name: squat on step",
        "name",
        "not a valid name",
        "name: squat on step",
    ),
    Case(
        "duplicate phase names",
        TASK,
        "  - name: foot_on_step",
        "  - name: stand  # was foot_on_step",
        "phases[1].name",
        "duplicate phase name 'stand'",
        "was foot_on_step",
    ),
    Case(
        "duplicate YAML key",
        TASK,
        "        kind: planar\n        yaw: 0.0\n",
        "        kind: planar\n        yaw: 0.0\n        kind: point\n",
        "phases[1].contacts[1].kind",
        "duplicate key 'kind'",
        "kind: point",
    ),
    Case(
        "duplicate body name",
        ENV,
        "\nregions:",
        "\n  - {name: step, shape: sphere, radius: 0.1, position: [2.0, 0.0, 0.1]}\nregions:",
        "bodies[1].name",
        "duplicate body name 'step'",
        "shape: sphere",
    ),
    Case(
        "transition between non-consecutive phases",
        TASK,
        "  - from: stand\n    to: foot_on_step\n",
        "  - from: foot_on_step\n    to: stand\n",
        "transitions[0].to",
        "'stand' does not follow 'foot_on_step'",
        "    to: stand",
    ),
    Case(
        "joint value outside its limits",
        TASK,
        "r_leg_kny: 1.0",
        "r_leg_kny: 3.5",
        "phases[1].nominal[0].joints.r_leg_kny",
        "outside the joint limits",
        "r_leg_kny: 3.5",
    ),
    Case(
        "unknown joint",
        TASK,
        "r_leg_kny: 1.0",
        "r_leg_knee: 1.0",
        "phases[1].nominal[0].joints.r_leg_knee",
        "unknown joint 'r_leg_knee'",
        "r_leg_knee",
        "r_leg_kny",
    ),
    Case(
        "python object tag",
        TASK,
        "pelvis_height_min: 0.7",
        "pelvis_height_min: !!python/object/apply:os.system ['touch pwned']",
        "success.pelvis_height_min",
        "unsupported YAML tag",
        "!!python",
    ),
    Case(
        "python name tag",
        TASK,
        "pelvis_height_min: 0.7",
        "pelvis_height_min: !!python/name:os.system",
        "success.pelvis_height_min",
        "unsupported YAML",
        "!!python",
    ),
    Case(
        "bad regex in a servo group",
        ROBOT,
        '"[lr]_leg_ak[xy]"',
        '"[lr]_leg_ak[xy"',
        "servo[0].joints",
        "invalid regular expression",
        '_leg_ak[xy"',
    ),
    Case(
        "box without its size",
        ENV,
        "shape: box, size: [0.4, 0.6, 0.1], ",
        "shape: box, ",
        "bodies[0]",
        "a box needs 'size'",
        "name: step",
    ),
    Case(
        "cylinder without its radius",
        ENV,
        "shape: box, size: [0.4, 0.6, 0.1], ",
        "shape: cylinder, length: 0.3, ",
        "bodies[0]",
        "a cylinder needs 'radius'",
        "name: step",
    ),
    Case(
        "planar contact on a non-foot",
        TASK,
        "{point: r_foot, surface: ground.top",
        "{point: r_hand, surface: ground.top",
        "phases[0].contacts[1].point",
        "unknown foot (planar contact) 'r_hand'",
        "point: r_hand",
    ),
    Case(
        "yaw on a point contact",
        TASK,
        "{point: r_foot, surface: ground.top, kind: planar,",
        "{point: r_hand, surface: ground.top,",
        "phases[0].contacts[1]",
        "'yaw' applies to planar contacts only",
        "point: r_hand",
    ),
    Case(
        "unknown torque-limit raise path",
        TASK,
        STAND_COSTS,
        STAND_COSTS.replace(
            "\n  - name", "\n    on_torque_limit: {raise: {orientation.utorsoo: 10}}\n  - name"
        ),
        "phases[0].on_torque_limit.raise.orientation.utorsoo",
        "unknown cost path 'orientation.utorsoo'",
        "orientation.utorsoo",
        "orientation.utorso",
    ),
    Case(
        "released contact not in contact",
        TASK,
        "      - {swing: r_foot, clearance",
        "      - {release: r_hand}\n      - {swing: r_foot, clearance",
        "transitions[0].motions[0]",
        "'r_hand' is not in contact in 'stand'",
        "release: r_hand",
    ),
    Case(
        "force check on an unknown foot",
        TASK,
        "force_above: {r_foot: 200.0}",
        "force_above: {r_fot: 200.0}",
        "transitions[0].done_when.force_above.r_fot",
        "unknown foot 'r_fot'",
        "r_fot",
        "r_foot",
    ),
    Case(
        "final contact on an unknown surface",
        TASK,
        "r_foot: step.top}",
        "r_foot: stpe.top}",
        "success.final_contacts.r_foot",
        "unknown surface 'stpe.top'",
        "stpe.top",
        "step.top",
    ),
    Case(
        "missing robot file",
        TASK,
        "robot: atlas/robot.yaml",
        "robot: atlas/robto.yaml",
        "robot",
        "file not found",
        "robot: atlas/robto.yaml",
    ),
    Case(
        "missing environment file",
        TASK,
        "environment: flat_ground.yaml",
        "environment: flat_groud.yaml",
        "environment",
        "file not found",
        "environment:",
    ),
    Case(
        "missing URDF",
        ROBOT,
        "urdf: atlas.urdf",
        "urdf: atlas2.urdf",
        "urdf",
        "file not found",
        "urdf: atlas2.urdf",
    ),
]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_is_reported_with_file_line_and_field(project: Path, case: Case) -> None:
    edit(project / case.file, case.old, case.new)
    expect_problem(
        project,
        case.file,
        case.path,
        case.message,
        line_of(project / case.file, case.at),
        case.suggestion,
    )


def test_python_tag_is_never_executed(project: Path) -> None:
    marker = project / "pwned"
    edit(
        project / TASK,
        "pelvis_height_min: 0.7",
        f"pelvis_height_min: !!python/object/apply:os.system ['touch {marker}']",
    )
    code, _, _ = check(project / TASK)
    assert code == 2
    assert not marker.exists()


def test_yaml_syntax_error_has_line_and_column(project: Path) -> None:
    edit(project / TASK, "name: squat_on_step\n", "name: squat_on_step: again\n")
    line = line_of(project / TASK, "squat_on_step: again")
    column = "name: squat_on_step: again".index(": again") + 1
    expect_problem(
        project, TASK, "<file>", "invalid YAML: mapping values are not allowed", line, column=column
    )


def test_tab_indentation_is_a_syntax_error(project: Path) -> None:
    edit(project / TASK, "  pelvis_height_min: 0.7", "\tpelvis_height_min: 0.7")
    expect_problem(
        project, TASK, "<file>", "invalid YAML", line_of(project / TASK, "\tpelvis"), column=1
    )


def test_unclosed_bracket_in_the_environment_file(project: Path) -> None:
    edit(project / ENV, "position: [0.35, 0.0, 0.05]", "position: [0.35, 0.0, 0.05")
    code, output, reported = check(project / TASK)
    assert code == 2 and "Traceback" not in output
    (problem,) = reported
    assert Path(problem.file).name == ENV
    assert problem.path == "<file>" and "invalid YAML" in problem.message
    assert problem.line is not None and problem.line >= line_of(project / ENV, "[0.35, 0.0, 0.05")


def test_alias_bomb_is_refused_quickly(project: Path) -> None:
    lines = ["lol0: &l0 [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    for level in range(1, 10):  # 9**10 = 3.5e9 strings if expanded
        lines.append(f"lol{level}: &l{level} [" + ", ".join([f"*l{level - 1}"] * 9) + "]")
    (project / TASK).write_text("\n".join(lines) + "\nname: bomb\n")
    start = time.perf_counter()
    expect_problem(project, TASK, "<file>", "expands to more than", None)
    assert time.perf_counter() - start < 2.0


def test_deep_nesting_is_refused(project: Path) -> None:
    (project / TASK).write_text("name: " + "[" * 5000 + "]" * 5000 + "\n")
    expect_problem(project, TASK, "<file>", "nested too deeply", None)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"name: squat\x00\n", "NUL bytes"),
        (b"name: caf\xe9\n", "not UTF-8"),
        (bytes(range(256)), "NUL bytes"),
        (b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR", "NUL bytes"),
    ],
    ids=["NUL", "latin-1", "all bytes", "PNG"],
)
def test_binary_file(project: Path, content: bytes, message: str) -> None:
    (project / TASK).write_bytes(content)
    expect_problem(project, TASK, "<file>", message, None)


@pytest.mark.parametrize(
    "content",
    ["", "\n\n", "# only a comment\n", "---\n"],
    ids=["empty", "blank", "comment", "document marker"],
)
def test_empty_file(project: Path, content: str) -> None:
    (project / TASK).write_text(content)
    expect_problem(project, TASK, "<file>", "the file is empty", None)


@pytest.mark.parametrize(
    "content", ["- a\n- b\n", "just text\n", "42\n"], ids=["list", "string", "number"]
)
def test_file_that_is_not_a_mapping(project: Path, content: str) -> None:
    (project / TASK).write_text(content)
    expect_problem(project, TASK, "<file>", "must hold a mapping", 1)


def test_missing_task_file(tmp_path: Path) -> None:
    code, output, reported = check(tmp_path / "nope.yaml")
    assert code == 2 and "Traceback" not in output
    (problem,) = reported
    assert problem.file == str(tmp_path / "nope.yaml") and "file not found" in problem.message


def test_a_directory_is_not_a_task(tmp_path: Path) -> None:
    code, output, reported = check(tmp_path)
    assert code == 2 and "Traceback" not in output
    assert "is a directory" in reported[0].message


def test_robot_file_pointing_at_a_folder(project: Path) -> None:
    edit(project / TASK, "robot: atlas/robot.yaml", "robot: atlas")
    expect_problem(project, TASK, "robot", "file not found", line_of(project / TASK, "robot:"))


def test_servo_groups_must_cover_every_joint(project: Path) -> None:
    edit(project / ROBOT, '|neck_ay"', '"')
    expect_problem(
        project,
        ROBOT,
        "servo",
        "no servo group matches joint 'neck_ay'",
        line_of(project / ROBOT, "servo:"),
    )


def test_every_problem_is_reported_at_once(project: Path) -> None:
    edit(project / TASK, "samples: 4", "samples: 0")
    edit(project / TASK, "max: 0.6", "max: .nan")
    edit(project / TASK, "clearance: 0.05", "clearance: high")
    code, _, reported = check(project / TASK)
    assert code == 2
    assert {r.path for r in reported} == {
        "phases[1].contacts[1].region.samples",
        "phases[1].costs.keep_out[0].max",
        "transitions[0].motions[0].clearance",
    }


def test_merge_keys_override_without_a_duplicate_error(project: Path) -> None:
    """`<<: *defaults` followed by an override is YAML's merge, not a duplicate key."""
    edit(
        project / TASK,
        "        joints: {l_leg_hpy: -0.2,",
        "        joints: &stand {l_leg_hpy: -0.2,",
    )
    edit(project / TASK, "joints: {r_leg_hpy: -0.9,", "joints: {<<: *stand, r_leg_hpy: -0.9,")
    code, output, _ = check(project / TASK)
    assert code == 0, output
    joints = load_task(project / TASK).task.phases[1].nominal[0].joints
    assert joints["r_leg_hpy"] == -0.9 and joints["r_leg_kny"] == 1.0  # overridden
    assert joints["l_arm_shx"] == -1.2 and joints["l_leg_kny"] == 0.4  # merged


def test_duplicate_key_after_a_merge_is_still_an_error(project: Path) -> None:
    edit(
        project / TASK,
        "        joints: {l_leg_hpy: -0.2,",
        "        joints: &stand {l_leg_hpy: -0.2,",
    )
    edit(
        project / TASK,
        "joints: {r_leg_hpy: -0.9,",
        "joints: {<<: *stand, r_leg_hpy: -0.9, r_leg_hpy: -0.8,",
    )
    expect_problem(
        project,
        TASK,
        "phases[1].nominal[0].joints.r_leg_hpy",
        "duplicate key",
        line_of(project / TASK, "r_leg_hpy: -0.8"),
    )


def test_valid_task_passes_and_prints_a_summary(project: Path) -> None:
    code, output, reported = check(project / TASK)
    assert code == 0, output
    assert not reported
    assert "task 'squat_on_step' is valid" in output
    assert re.search(r"robot\s+atlas .*, \d+ joints", output)
    assert re.search(r"environment\s+flat_ground .*, 1 bodies", output)
    assert re.search(r"phase stand\s+1 candidates\s+l_foot@ground.top, r_foot@ground.top", output)
    assert re.search(
        r"phase foot_on_step\s+4 candidates\s+l_foot@ground.top, r_foot@step.top", output
    )
    assert "1 transitions" in output


def test_repository_copy_of_the_task_passes() -> None:
    code, output, _ = check(ROOT / "tests" / "data" / TASK)
    assert code == 0, output
