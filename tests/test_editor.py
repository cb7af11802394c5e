"""The pose editor without a browser: text-splice saving, the editing session, the command.

Oracles: a YAML parser reads every edited file back (values, and everything else unchanged),
`load_task` re-validates saved files, and static equilibrium on flat ground is checked
against the support polygon (balanced exactly when the centre of mass projects inside the
convex hull of the sole corners).
"""

from __future__ import annotations

import difflib
import os
import select
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
import yaml
from editor_files import DATA, task_copy
from scipy.spatial import ConvexHull

from contactplan.edit.save import (
    NominalEditError,
    NominalPose,
    edit_nominal_text,
    number,
    save_nominal,
)
from contactplan.edit.session import EditSession
from contactplan.model.robot import RobotModel
from contactplan.plan.candidates import nominal_configurations
from contactplan.spec.errors import SpecError
from contactplan.spec.project import load_task

# --- text splicing -------------------------------------------------------------------------


def _changed_lines(old: str, new: str) -> set[int]:
    """1-based line numbers of `old` that the edit replaced."""
    out: set[int] = set()
    matcher = difflib.SequenceMatcher(a=old.splitlines(), b=new.splitlines(), autojunk=False)
    for tag, i1, i2, _, _ in matcher.get_opcodes():
        if tag != "equal":
            out.update(range(i1 + 1, max(i2, i1 + 1) + 1))
    return out


def test_number_format():
    assert number(-0.0) == "0.0"
    assert number(-0.00001) == "0.0"
    assert number(1.234567) == "1.2346"
    assert number(2) == "2.0"
    assert number(-1.5559) == "-1.5559"


def test_edit_keeps_comments_and_layout():
    text = (DATA / "seated_foot_out.yaml").read_text()
    pose = NominalPose((0.01, -0.02, 1.0), (0.0, 0.05, 0.0),
                       {"l_leg_hpy": -1.5559, "l_leg_aky": -0.6, "r_arm_elx": -1.2,
                        "back_bkx": 0.1, "neck_ay": 0.25})
    new = edit_nominal_text(text, 0, 0, pose)
    # only lines of the first nominal pose changed, and the comment inside its flow mapping
    # stays on its line
    lines = text.splitlines()
    first = lines.index("      - base: {position: [0.03, 0.0, 1.02]}") + 1
    assert _changed_lines(text, new) <= set(range(first, first + 5))
    assert "l_leg_aky: -0.6, r_leg_aky: -0.55,   # feet pulled back under the knees" in new
    assert all(len(line) <= 100 for line in new.splitlines())
    old_data, new_data = yaml.safe_load(text), yaml.safe_load(new)
    entry = new_data["phases"][0]["nominal"][0]
    assert entry["base"] == {"position": [0.01, -0.02, 1.0], "rpy": [0.0, 0.05, 0.0]}
    expected = dict(old_data["phases"][0]["nominal"][0]["joints"])
    expected.update(pose.joints)
    assert entry["joints"] == expected
    new_data["phases"][0]["nominal"] = old_data["phases"][0]["nominal"]
    assert new_data == old_data  # nothing else changed


def test_edit_adds_base_before_joints():
    text = (DATA / "seated_foot_out.yaml").read_text()
    pose = NominalPose((0.1, 0.0, 0.9), (0.0, 0.0, 0.0), {"r_leg_hpx": -0.45, "r_leg_kny": 1.2})
    new = edit_nominal_text(text, 1, 0, pose)
    assert "      - base: {position: [0.1, 0.0, 0.9]}\n" \
           "        joints: {r_leg_hpx: -0.45, r_leg_hpz: -0.3, r_leg_kny: 1.2}\n" in new
    entry = yaml.safe_load(new)["phases"][1]["nominal"][0]
    assert entry == {"base": {"position": [0.1, 0.0, 0.9]},
                     "joints": {"r_leg_hpx": -0.45, "r_leg_hpz": -0.3, "r_leg_kny": 1.2}}


@pytest.mark.parametrize("entry", [
    # block mappings, a comment after the last joint
    "    - base:\n        position: [0, 0, 1]\n      joints:\n        a: 1.0  # keep\n",
    # one flow mapping for the whole pose
    "    - {base: {position: [0, 0, 1]}, joints: {a: 1.0}}\n",
    # no joints yet, with `like` (a key the editor never touches)
    "    - like: first\n      base: {position: [0, 0, 1]}\n",
    # `joints:` left empty
    "    - base: {position: [0, 0, 1], rpy: [0, 0, 0]}\n      joints:\n",
    # an empty flow mapping, and no base
    "    - {joints: {}}\n",
])
def test_edit_styles(entry):
    text = f"# head\nphases:\n  - name: p\n    nominal:\n{entry}  - name: q  # tail\n"
    pose = NominalPose((0.5, -0.25, 0.75), (0.1, 0.0, 0.0), {"a": 2.0, "b": -0.5})
    new = edit_nominal_text(text, 0, 0, pose)
    data = yaml.safe_load(new)
    edited = data["phases"][0]["nominal"][0]
    assert edited["base"] == {"position": [0.5, -0.25, 0.75], "rpy": [0.1, 0.0, 0.0]}
    assert edited["joints"] == {"a": 2.0, "b": -0.5}
    assert data["phases"][1] == {"name": "q"}
    assert new.startswith("# head\n") and new.endswith("  - name: q  # tail\n")
    if "# keep" in entry:
        assert "a: 2.0  # keep" in new
    if "like" in entry:
        assert edited["like"] == "first"


def test_edit_refuses_anchors_and_merges():
    pose = NominalPose((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), {"a": 1.0})
    aliased = ("common: &j {a: 0.5}\nphases:\n  - name: p\n    nominal:\n"
               "      - {base: {position: [0, 0, 1]}, joints: *j}\n")
    with pytest.raises(NominalEditError, match="anchor"):
        edit_nominal_text(aliased, 0, 0, pose)
    merged = ("common: &j {a: 0.5}\nphases:\n  - name: p\n    nominal:\n"
              "      - {base: {position: [0, 0, 1]}, joints: {<<: *j, b: 1.0}}\n")
    with pytest.raises(NominalEditError, match="merge"):
        edit_nominal_text(merged, 0, 0, pose)


def test_failed_validation_leaves_the_file(tmp_path):
    path = task_copy(tmp_path, "squat_task.yaml")
    before = path.read_text()
    pose = NominalPose((0.0, 0.0, 0.9), (0.0, 0.0, 0.0), {"l_leg_kny": 0.5})

    def refuse(tmp: Path) -> None:
        assert tmp.read_text() != before
        raise NominalEditError("no")

    with pytest.raises(NominalEditError):
        save_nominal(path, 0, 0, pose, refuse)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["squat_task.yaml"]


# --- the session ----------------------------------------------------------------------------


def _support_hull_contains(session: EditSession) -> bool:
    robot = session.robot
    robot.update(session.q)
    corners = np.array([robot.position(f)[:2] for c in session.contacts for f in c.force_frames])
    hull = ConvexHull(corners)
    com = robot.com()[:2]
    return bool(np.all(hull.equations[:, :2] @ com + hull.equations[:, 2] <= 0))


@pytest.fixture
def stand(tmp_path) -> EditSession:
    return EditSession(load_task(task_copy(tmp_path, "squat_task.yaml")), "stand")


def test_drag_keeps_contacts_and_limits(stand):
    s = stand
    report = s.snap()
    assert report.worst_contact_error < 1e-4
    frame = s.handles["r_hand"]
    s.robot.update(s.q)
    start = s.robot.position(frame)
    position, wxyz = s.handle_pose("r_hand")
    report = s.drag("r_hand", position + np.array([0.1, 0.0, 0.2]), wxyz)
    s.robot.update(s.q)
    moved = s.robot.position(frame) - start
    assert moved[2] > 0.15 and moved[0] > 0.05
    assert report.worst_contact_error < 1e-3  # the feet stayed on their targets
    assert np.all(s.q[7:] >= s.robot.q_min - 1e-9) and np.all(s.q[7:] <= s.robot.q_max + 1e-9)
    margins = dict(report.joint_margins)
    j = s.robot.joint_names.index("r_arm_shx")
    assert margins["r_arm_shx"] == pytest.approx(
        min(s.q[7 + j] - s.robot.q_min[j], s.robot.q_max[j] - s.q[7 + j]))
    assert [m for _, m in report.joint_margins] == sorted(m for _, m in report.joint_margins)


def test_equilibrium_matches_support_polygon(stand):
    s = stand
    report = s.snap()
    assert report.balanced and _support_hull_contains(s)
    assert 0.0 < report.torque_ratio < 1.0
    position, wxyz = s.handle_pose("pelvis")
    for _ in range(4):  # lean far forward, the feet held
        position = position + np.array([0.12, 0.0, 0.0])
        report = s.drag("pelvis", position, wxyz)
        assert report.balanced == _support_hull_contains(s)
    assert not report.balanced and report.residual > 1.0


def test_optimize_and_back(stand):
    s = stand
    position, wxyz = s.handle_pose("l_hand")
    s.drag("l_hand", position + np.array([0.0, 0.1, 0.15]), wxyz)
    edited = s.q.copy()
    record = s.optimize()
    assert record["feasible"], record["violations"]
    assert np.allclose(s.q, record["q"])
    report = s.report()
    assert report.worst_contact_error <= s.loaded.task.planner.contact_tolerance
    assert report.balanced
    s.back_to_edited()
    assert np.allclose(s.q, edited)


def test_save_round_trip(tmp_path):
    path = task_copy(tmp_path, "seated_foot_out.yaml")
    original = path.read_text()
    s = EditSession(load_task(path), "right_foot_out")
    inherited = s.inherited_q.copy()
    s.snap()
    position, wxyz = s.handle_pose("r_foot")  # sampled on the platform: slides on it
    s.drag("r_foot", position + np.array([0.04, -0.03, 0.0]), wxyz)
    result = s.save()
    saved = path.read_text()
    # the sit phase, every comment and the rest of the file are untouched
    head = original.split("  - name: right_foot_out")[0]
    assert saved.startswith(head)
    tail = original.split("      - joints: {r_leg_hpx: -0.4, r_leg_hpz: -0.3}\n")[1]
    assert saved.endswith(tail)
    # the file re-validates and reads back as the edited pose
    loaded = load_task(path)
    q = nominal_configurations(loaded, RobotModel(loaded.urdf_path, loaded.robot))[1][0]
    assert np.max(np.abs(q[7:] - s.q[7:])) < 1e-4 and np.max(np.abs(q[:3] - s.q[:3])) < 1e-4
    # a joint is written only when it was there already or differs from the inherited pose
    names = s.robot.joint_names
    for name in result.joints_written:
        j = names.index(name)
        assert name in ("r_leg_hpx", "r_leg_hpz") or abs(s.q[7 + j] - inherited[7 + j]) > 4e-5
    # saving the same pose again changes nothing
    s.save()
    assert path.read_text() == saved


def test_session_input_errors(tmp_path):
    loaded = load_task(task_copy(tmp_path, "squat_task.yaml"))
    with pytest.raises(SpecError, match="did you mean 'stand'"):
        EditSession(loaded, "stnad")
    with pytest.raises(SpecError, match="no nominal\\[3\\]"):
        EditSession(loaded, "stand", nominal=3)


# --- the command ----------------------------------------------------------------------------


CLI = [sys.executable, "-c", "from contactplan.cli import app; app()"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_cli_edit_serves_on_loopback(tmp_path):
    path = task_copy(tmp_path, "squat_task.yaml")
    port = _free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        CLI + ["edit", str(path), "--phase", "stand",
         "--port", str(port)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        env=env)
    try:
        url = None
        deadline = time.monotonic() + 30
        assert proc.stdout is not None
        while url is None and time.monotonic() < deadline:
            ready, _, _ = select.select([proc.stdout], [], [], 1.0)
            if ready:
                line = proc.stdout.readline()
                if line.startswith("open "):
                    url = line.split()[1]
            assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        assert url == f"http://127.0.0.1:{port}"
        with urllib.request.urlopen(url, timeout=10) as response:
            assert response.status == 200
            assert b"<html" in response.read(2000).lower()
    finally:
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=20)
    assert code == 0


def test_cli_edit_unknown_phase(tmp_path):
    path = task_copy(tmp_path, "squat_task.yaml")
    done = subprocess.run(CLI + ["edit", str(path),
                           "--phase", "nope"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert "no phase 'nope'" in done.stderr and "Traceback" not in done.stderr
