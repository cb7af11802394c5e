"""The real centre of mass against the feet's support, found in a run log (analysis/balance.py).

The oracle is a synthetic log written with `RunLogger` and worked out by hand: a two-link
robot (a 50 kg pelvis whose mass sits at its origin, a 10 kg arm on a vertical hinge, its
mass 0.3 m from the hinge), so its centre of mass is the pelvis origin plus 0.05 m along the
arm; two feet whose sole corners span x -0.1..0.1, y -0.15..0.15. The pelvis moves +x at
0.1 m/s from x = 5 mm with the arm turned to +y: the centre of mass is (0.1 t + 0.005, 0.05);
it leaves the support at 0.95 s and is 1 cm past its edge at 1.05 s. From 1.6 s a hand
presses on a table: the feet no longer carry the body alone.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from log_fixtures import two_feet_robot_yaml

from contactplan.analysis.balance import balance_track, overhangs, signed_margin
from contactplan.analysis.rundata import load_run
from contactplan.analysis.summary import summarize
from contactplan.log import RunLogger

DT = 1e-3
TICKS = 2001  # 0 .. 2 s
URDF = """<robot name="leaner">
  <link name="pelvis">
    <inertial><origin xyz="0 0 0"/><mass value="50"/>
      <inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <link name="arm">
    <inertial><origin xyz="0.3 0 0"/><mass value="10"/>
      <inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="pelvis"/><child link="arm"/><origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="100" velocity="1"/>
  </joint>
</robot>
"""
CORNERS = {"fl": (0.1, 0.05), "fr": (0.1, -0.05), "br": (-0.1, -0.05), "bl": (-0.1, 0.05)}
ROBOT_YAML = two_feet_robot_yaml("leaner", CORNERS, sole="{side}_sole")
FEET_Y = {"l": 0.1, "r": -0.1}
HAND_FROM = 1.6  # [s] a hand presses on the table from then on
X0 = 0.005  # [m] the pelvis at t = 0


def write_log(path: Path) -> None:
    with RunLogger(path) as log:
        log.attach("robot.yaml", ROBOT_YAML.encode(), "application/yaml")
        log.attach("leaner.urdf", URDF.encode(), "application/xml")
        log.phase(0.0, "stand", "enter")
        log.phase(1.5, "stand", "exit")
        log.phase(1.5, "lean", "enter")
        for k in range(TICKS):
            t = k * DT
            log.log("/truth/base", t, {"position": [0.1 * t + X0, 0.0, 1.0],
                                        "orientation": [0.0, 0.0, 0.0, 1.0],
                                        "linear_velocity": [0.1, 0.0, 0.0]})
            log.log("/joint_states", t, {"name": ["hinge"], "position": [np.pi / 2],
                                          "velocity": [0.0], "effort": [0.0]})
            log.log("/sensors/foot_ft", t, {"sensors": [
                {"name": "l_foot", "upward_force": 300.0},
                {"name": "r_foot", "upward_force": 300.0}]})
            if k % 10 == 0:
                touches = [{"link": f"{side}_foot", "body": "ground", "normal_force": 300.0}
                           for side in FEET_Y]
                if t >= HAND_FROM - 1e-9:
                    touches.append({"link": "arm", "body": "table", "normal_force": 100.0})
                log.log("/contacts/truth", t, {"contacts": touches})
            if k % 20 == 0:
                log.log_tf(t, [("world", f"{side}_c_{c}", [x, y0 + y, 0.0], [0.0, 0.0, 0.0, 1.0])
                               for side, y0 in FEET_Y.items() for c, (x, y) in CORNERS.items()])


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("balance") / "run.mcap"
    write_log(path)
    return path


def test_signed_margin_of_a_square() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    margin, outward = signed_margin(np.array([0.5, 0.2]), square)
    assert margin == pytest.approx(0.2)
    np.testing.assert_allclose(outward, [0.0, -1.0], atol=1e-12)
    margin, outward = signed_margin(np.array([1.3, 1.4]), square)  # off a corner
    assert margin == pytest.approx(-0.5)
    np.testing.assert_allclose(outward, [0.6, 0.8], atol=1e-12)
    margin, _ = signed_margin(np.array([0.5, 0.5]), square[:2])  # no area: no margin
    assert np.isnan(margin)


def test_the_centre_of_mass_and_its_margin_follow_the_masses(log_path: Path) -> None:
    track = balance_track(load_run(log_path))
    assert track is not None
    assert len(track.t) == 101  # every /tf sample, 20 ms apart
    np.testing.assert_allclose(track.com[:, 0], 0.1 * track.t + X0, atol=1e-9)
    np.testing.assert_allclose(track.com[:, 1], 0.05, atol=1e-9)
    np.testing.assert_allclose(track.com[:, 2], 1.0 + 0.2 / 6, atol=1e-9)
    on_feet = track.t < HAND_FROM - 1e-9
    # inside, the nearest edge is the front one (x 0.1) or a side (0.1 from y 0.05)
    expected = np.minimum(0.1 - (0.1 * track.t + X0), 0.1)
    np.testing.assert_allclose(track.margin[on_feet], expected[on_feet], atol=1e-9)
    assert np.all(np.isnan(track.margin[~on_feet]))  # the hand takes part in the support
    assert all(feet == ("l_foot", "r_foot") for feet in track.feet)


def test_the_overhang_is_found_until_another_contact_takes_part(log_path: Path) -> None:
    run = load_run(log_path)
    track = balance_track(run)
    assert track is not None
    (found,) = overhangs(track, run)
    assert found.start_s == pytest.approx(1.06)  # 1 cm outside from 1.05 s: the next sample
    assert found.worst_s == pytest.approx(1.58)  # the last sample on the feet alone
    assert found.distance == pytest.approx(0.063, abs=1e-9)
    np.testing.assert_allclose(found.direction, [1.0, 0.0], atol=1e-9)
    assert found.feet == ("l_foot", "r_foot")


def test_the_replay_summary_reports_balance_per_phase_and_among_its_findings(
        log_path: Path) -> None:
    summary = summarize(log_path)
    phases = {p["phase"]: p for p in summary["balance"]["per_phase"]}
    assert phases["stand"]["min_margin_m"] == pytest.approx(-0.053, abs=1e-9)
    assert phases["stand"]["min_margin_time_s"] == pytest.approx(1.48)
    assert phases["lean"]["min_margin_m"] == pytest.approx(-0.063, abs=1e-9)
    assert phases["lean"]["samples_on_feet"] == 5  # 1.50 .. 1.58 s
    texts = [f["what"] for f in summary["findings"]]
    assert any(text.startswith("centre of mass leaves the support of l_foot and r_foot")
               and "6.3 cm outside" in text for text in texts), texts


def test_a_log_without_the_urdf_says_why_it_has_no_balance(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    with RunLogger(path) as log:
        log.attach("robot.yaml", ROBOT_YAML.encode(), "application/yaml")
        log.log("/truth/base", 0.0, {"position": [0.0, 0.0, 1.0],
                                      "orientation": [0.0, 0.0, 0.0, 1.0],
                                      "linear_velocity": [0.0, 0.0, 0.0]})
    assert "URDF" in summarize(path)["balance"]["skipped"]
