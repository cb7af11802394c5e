"""Contacts the plan did not ask for, found in a run log (analysis/unplanned.py).

The oracle is a synthetic log written with `RunLogger`, its contacts laid out by hand. The
robot: pelvis -> torso -> arm -> hand and pelvis -> head, each a revolute joint, the `palm`
point welded to `arm` (as a wrist point sits on the forearm link before the hand's), and two
feet. The task: `stand` (feet on the ground), `lean` (feet, and the palm on the table),
`stand_again` (feet); each phase lasts 1 s. The robot weighs 100 kg: touches peaking below
0.03 x 981 N = 29.4 N are grazing. Samples every 0.01 s, 0 .. 2.99 s:
- the feet on the ground throughout: planned;
- the arm on the table in `stand` (the next phase's contact: the transition reaches for it)
  and the hand on it in `lean` (one joint from the palm's link): planned; the arm on it in
  `stand_again` (2.00 .. 2.49 s, 80 N): unplanned;
- the head on the table in `lean`, 1.20 .. 1.39 and 1.60 .. 1.79 s (two intervals, 0.21 s
  apart), 50 N then 120 N: unplanned, one finding;
- the torso on the post, an obstacle of the environment, 10 N at 0.50 .. 0.59 s (grazing, not
  reported) and 300 N at 2.60 .. 2.99 s (to the end of the log): unplanned in any phase.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from contactplan.analysis.rundata import load_run
from contactplan.analysis.summary import summarize
from contactplan.analysis.unplanned import grouped, unplanned_contacts
from contactplan.log import RunLogger

ROBOT_YAML = """name: toy
urdf: toy.urdf
base_link: pelvis
torso_link: torso
points: {palm: palm}
feet:
  l_foot: {link: l_foot, sole: l_foot, toe: l_foot, corners: [l_foot]}
  r_foot: {link: r_foot, sole: r_foot, toe: r_foot, corners: [r_foot]}
servo: [{joints: '.*', kp: 1.0, kd: 0.1}]
"""


def _urdf() -> str:
    links = ["pelvis", "torso", "arm", "hand", "palm", "head", "l_foot", "r_foot"]
    joints = [("torso", "pelvis", "revolute"), ("arm", "torso", "revolute"),
              ("hand", "arm", "revolute"), ("palm", "arm", "fixed"),
              ("head", "torso", "revolute"), ("l_foot", "pelvis", "revolute"),
              ("r_foot", "pelvis", "revolute")]
    body = "".join(f'<link name="{n}"/>' for n in links)
    for child, parent, kind in joints:
        limit = '<limit lower="-1" upper="1" effort="10" velocity="1"/>' \
            if kind == "revolute" else ""
        body += (f'<joint name="{child}_joint" type="{kind}"><parent link="{parent}"/>'
                 f'<child link="{child}"/>{limit}</joint>')
    return f'<robot name="toy">{body}</robot>'


ENVIRONMENT_YAML = """name: room
ground: {height: 0.0}
bodies:
  - {name: table, shape: box, size: [0.5, 0.5, 0.8], position: [0.5, 0.0, 0.4]}
  - {name: post, shape: box, size: [0.05, 0.05, 2.0], position: [0.0, 0.5, 1.0], obstacle: true}
"""

FEET = """      - {point: l_foot, surface: ground.top, kind: planar, at: [0.0, 0.1], yaw: 0.0}
      - {point: r_foot, surface: ground.top, kind: planar, at: [0.0, -0.1], yaw: 0.0}
"""
TASK_YAML = f"""name: lean_on_table
robot: robot.yaml
environment: room.yaml
phases:
  - name: stand
    contacts:
{FEET}  - name: lean
    contacts:
{FEET}      - {{point: palm, surface: table.top, at: [0.0, 0.0]}}
  - name: stand_again
    contacts:
{FEET}"""

PHASES = ["stand", "lean", "stand_again"]


def _touches(t: float) -> list[dict[str, object]]:
    out: list[dict[str, object]] = [
        {"link": "l_foot", "body": "ground", "normal_force": 400.0},
        {"link": "r_foot", "body": "ground", "normal_force": 400.0}]
    if t < 1.0:
        out.append({"link": "arm", "body": "table", "normal_force": 60.0})
    elif t < 2.0:
        out.append({"link": "hand", "body": "table", "normal_force": 60.0})
    elif t < 2.495:
        out.append({"link": "arm", "body": "table", "normal_force": 80.0})
    if 1.195 < t < 1.395:
        out.append({"link": "head", "body": "table", "normal_force": 50.0})
    if 1.595 < t < 1.795:
        out.append({"link": "head", "body": "table", "normal_force": 120.0})
    if 0.495 < t < 0.595:
        out.append({"link": "torso", "body": "post", "normal_force": 10.0})
    if t > 2.595:
        out.append({"link": "torso", "body": "post", "normal_force": 300.0})
    return out


def write_log(path: Path, files: tuple[str, ...] = ("task", "robot", "environment", "urdf"),
              abort_at: float | None = None) -> None:
    attachments = {"task": ("lean_on_table.yaml", TASK_YAML),
                   "robot": ("robot.yaml", ROBOT_YAML),
                   "environment": ("room.yaml", ENVIRONMENT_YAML),
                   "urdf": ("toy.urdf", _urdf())}
    with RunLogger(path) as log:
        log.metadata("robot", {"mass": "100.0"})
        for key in files:
            name, text = attachments[key]
            log.attach(name, text.encode(), "application/xml" if name.endswith(".urdf")
                       else "application/yaml")
        for k, phase in enumerate(PHASES):
            log.log("/phase", float(k), {"phase": phase, "event": "enter", "reason": ""})
            if abort_at is not None and k + 1 == len(PHASES):
                log.log("/phase", abort_at, {"phase": phase, "event": "abort", "reason": "tilt"})
            else:
                log.log("/phase", k + 1.0 - 1e-3, {"phase": phase, "event": "exit",
                                                    "reason": ""})
        for k in range(300):
            t = round(k * 0.01, 2)
            log.log("/contacts/truth", t, {"contacts": _touches(t)})


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("unplanned") / "run.mcap"
    write_log(path)
    return path


def test_unplanned_contacts_are_the_touches_no_phase_contact_explains(log_path: Path) -> None:
    found = [(c.link, c.body, c.obstacle, c.phase, c.start_s, c.end_s, c.peak_force,
              c.peak_s) for c in unplanned_contacts(load_run(log_path))]
    assert found == [
        ("head", "table", False, "lean", 1.2, 1.39, 50.0, 1.2),
        ("head", "table", False, "lean", 1.6, 1.79, 120.0, 1.6),
        ("arm", "table", False, "stand_again", 2.0, 2.49, 80.0, 2.0),
        ("torso", "post", True, "stand_again", 2.6, 2.99, 300.0, 2.6),
    ]
    heads = [g for g in grouped(unplanned_contacts(load_run(log_path))) if g["link"] == "head"]
    assert len(heads) == 1 and heads[0]["intervals"] == 2
    assert heads[0]["duration_s"] == pytest.approx(0.38)
    assert heads[0]["peak_force"] == 120.0 and heads[0]["peak_s"] == pytest.approx(1.6)


def test_without_the_task_only_obstacles_and_without_the_environment_nothing(
        tmp_path: Path) -> None:
    no_task = tmp_path / "no_task.mcap"
    write_log(no_task, ("robot", "environment", "urdf"))
    assert [(c.link, c.body) for c in unplanned_contacts(load_run(no_task))] == [
        ("torso", "post")]
    no_env = tmp_path / "no_env.mcap"
    write_log(no_env, ("task", "robot", "urdf"))
    assert unplanned_contacts(load_run(no_env)) == []


def test_the_replay_lists_them_among_its_findings(log_path: Path) -> None:
    summary = summarize(log_path)
    assert [(c["link"], c["body"]) for c in summary["unplanned_contacts"]] == [
        ("head", "table"), ("head", "table"), ("arm", "table"), ("torso", "post")]
    lines = [(f["time_s"], f["what"]) for f in summary["findings"] if f["kind"] == "unplanned"]
    assert lines == [
        (1.2, "head presses on table, not a contact of the plan, from 'lean' on: 0.38 s in 2 "
              "intervals, up to 120 N at 1.600 s"),
        (2.0, "arm presses on table, not a contact of the plan, from 'stand_again' on: 0.49 s, "
              "up to 80 N at 2.000 s"),
        (2.6, "torso presses on post, an obstacle, from 'stand_again' on: 0.39 s, up to 300 N "
              "at 2.600 s"),
    ]


def test_touches_that_begin_after_an_abort_are_the_fall_not_findings(tmp_path: Path) -> None:
    path = tmp_path / "aborted.mcap"
    write_log(path, abort_at=2.55)  # the torso's 300 N on the post begins at 2.6 s
    summary = summarize(path)
    assert ("torso", "post") in [(c["link"], c["body"]) for c in summary["unplanned_contacts"]]
    lines = [f["what"] for f in summary["findings"] if f["kind"] == "unplanned"]
    assert [line.split(" presses")[0] for line in lines] == ["head", "arm"]
