"""Loaded feet that roll onto an edge, found in a run log (analysis/rolls.py).

The oracle is a synthetic log written with `RunLogger` and worked out by hand. The left foot
stands flat on a box tilted 0.2 rad about x (its corners 2 cm apart in height, not a roll),
then from 1.0 s rolls on it about its outer edge, 0.6 rad/s for 0.25 s: 1 cm up at 1.18 s
(as below), 0.1 sin(0.15) = 1.49 cm up from 1.25 s. The right foot lands on the ground
toe-up (0.2 rad about its heel edge) and settles flat by 0.3 s (a touchdown, not a roll),
then from 1.0 s rolls about its outer (-y) edge, 0.6 rad/s for 0.5 s: its inner corners,
0.1 m from that edge, are 1 cm up when sin(angle) = 0.1, at 1.167 s (the next /tf sample:
1.18 s), and 0.1 sin(0.3) = 2.96 cm up from 1.5 s on. Both carry 400 N throughout.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from log_fixtures import two_feet_robot_yaml

from contactplan.analysis.rolls import foot_rolls
from contactplan.analysis.rundata import load_run
from contactplan.analysis.summary import summarize
from contactplan.log import RunLogger

DT = 1e-3
TICKS = 2001  # 0 .. 2 s
MASS = 100.0  # kg: a foot counts as loaded from 49 N
CORNERS = {"fl": (0.15, 0.05), "fr": (0.15, -0.05), "br": (-0.1, -0.05), "bl": (-0.1, 0.05)}
ROBOT_YAML = two_feet_robot_yaml("roller", CORNERS)
SLOPE = 0.2  # [rad] the box under the left foot, about x
ENVIRONMENT_YAML = f"""name: slope_and_ground
ground: {{height: 0.0}}
bodies:
  - {{name: slope, shape: box, size: [1.0, 1.0, 0.1], position: [0.0, 0.4, 0.0],
     rpy: [{SLOPE}, 0.0, 0.0]}}
"""


def _left_corners(t: float) -> dict[str, list[float]]:
    """On the slope: the sole's corners turned with it, rolled about the outer edge."""
    c, s = math.cos(SLOPE), math.sin(SLOPE)
    roll = 0.6 * min(max(t - 1.0, 0.0), 0.25)
    out = {}
    for name, (x, y) in CORNERS.items():
        across = -0.05 + (y + 0.05) * math.cos(roll)  # in the slope's plane
        up = (y + 0.05) * math.sin(roll)  # along its normal
        out[f"l_c_{name}"] = [x, 0.4 + c * across - s * up, s * across + c * up]
    return out


def _right_corners(t: float) -> dict[str, list[float]]:
    toe_up = 0.2 * max(0.0, 1.0 - t / 0.3)  # about the heel edge x = -0.1
    roll = 0.6 * min(max(t - 1.0, 0.0), 0.5)  # about the outer edge y = -0.05
    out = {}
    for name, (x, y) in CORNERS.items():
        px = -0.1 + (x + 0.1) * math.cos(toe_up)
        pz = (x + 0.1) * math.sin(toe_up)
        py = -0.05 + (y + 0.05) * math.cos(roll)
        pz += (y + 0.05) * math.sin(roll)
        out[f"r_c_{name}"] = [px, -0.4 + py, pz]
    return out


def write_log(path: Path) -> None:
    with RunLogger(path) as log:
        log.metadata("robot", {"mass": str(MASS)})
        log.attach("robot.yaml", ROBOT_YAML.encode(), "application/yaml")
        log.attach("environment.yaml", ENVIRONMENT_YAML.encode(), "application/yaml")
        for k in range(TICKS):
            t = k * DT
            log.log("/sensors/foot_ft", t, {"sensors": [
                {"name": "l_foot", "upward_force": 400.0},
                {"name": "r_foot", "upward_force": 400.0}]})
            if k % 10 == 0:
                log.log("/contacts/truth", t, {"contacts": [
                    {"link": "l_foot", "body": "slope", "normal_force": 400.0},
                    {"link": "r_foot", "body": "ground", "normal_force": 400.0}]})
            if k % 20 == 0:
                corners = {**_left_corners(t), **_right_corners(t)}
                log.log_tf(t, [("world", name, p, [0.0, 0.0, 0.0, 1.0])
                               for name, p in corners.items()])


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("rolls") / "run.mcap"
    write_log(path)
    return path


def test_rolls_are_found_on_a_slope_as_on_the_ground_and_a_touchdown_is_not(
        log_path: Path) -> None:
    rolls = foot_rolls(load_run(log_path))
    assert sorted(roll.foot for roll in rolls) == ["l_foot", "r_foot"]
    left, roll = sorted(rolls, key=lambda r: r.foot)
    assert left.first_s == pytest.approx(1.18)
    assert left.worst_s == pytest.approx(1.26)  # the /tf sample after the roll stops
    assert left.lift == pytest.approx(0.1 * math.sin(0.15), abs=1e-6)
    assert set(left.edge) == {"l_c_fr", "l_c_br"}
    assert roll.start_s == pytest.approx(0.0)
    assert roll.first_s == pytest.approx(1.18)
    assert roll.worst_s == pytest.approx(1.5)
    assert roll.lift == pytest.approx(0.1 * math.sin(0.3), abs=1e-6)
    assert set(roll.edge) == {"r_c_fr", "r_c_br"}


def test_without_the_environment_file_the_sole_median_is_the_surface(
        log_path: Path, tmp_path: Path) -> None:
    run = load_run(log_path)
    run.attachments = [a for a in run.attachments if a.name != "environment.yaml"]
    assert sorted((r.foot, round(r.lift, 4)) for r in foot_rolls(run)) == [
        ("l_foot", round(0.1 * math.sin(0.15), 4)), ("r_foot", round(0.1 * math.sin(0.3), 4))]


def test_the_replay_summary_lists_the_roll_among_its_findings(log_path: Path) -> None:
    summary = summarize(log_path)
    assert sorted(r["foot"] for r in summary["foot_rolls"]) == ["l_foot", "r_foot"]
    texts = [f["what"] for f in summary["findings"]]
    assert any(text.startswith("r_foot rolls onto an edge while loaded (r_c_fr, r_c_br down): "
                               "a corner 3.0 cm up at 1.500 s") for text in texts), texts
    np.testing.assert_allclose([f["time_s"] for f in summary["findings"]
                                if f["what"].startswith("r_foot rolls")], [1.18])
