"""Loaded feet that slide, found in a run log (analysis/slides.py).

The oracle is a synthetic log written with `RunLogger`: the feet's sole corners on `/tf`
(one foot's as children of its link, the other's in the world frame, as the emulator logs
them) and the foot forces, with one slide, one roll onto the toe and one swing in it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from log_fixtures import two_feet_robot_yaml

from contactplan.analysis.rundata import load_run
from contactplan.analysis.slides import foot_slides
from contactplan.analysis.summary import summarize
from contactplan.log import RunLogger

DT = 1e-3
TICKS = 2001  # 0 .. 2 s
MASS = 100.0  # kg: a foot counts as loaded from 5 % of the weight, 49 N
CORNERS = {"fl": (0.15, 0.05), "fr": (0.15, -0.05), "br": (-0.1, -0.05), "bl": (-0.1, 0.05)}
ROBOT_YAML = two_feet_robot_yaml("slider", CORNERS)
YAW = math.pi / 2  # the left foot's link is turned 90 degrees: its corners are rotated


def _left(t: float) -> list[float]:
    """The left foot's link: loaded throughout, it slides 3 cm along y from 0.5 to 1.0 s."""
    slide = 0.03 * min(max((t - 0.5) / 0.5, 0.0), 1.0)
    return [0.0, 0.2 + slide, 0.0]


def _right_corners(t: float) -> dict[str, list[float]]:
    """The right foot: rolls onto its toe edge (heel up 0.3 rad) from 0.5 to 1.0 s, flat
    again by 1.2 s, swings 10 cm forward unloaded until 1.6 s, then stands there."""
    pitch = 0.3 * max(0.0, min((t - 0.5) / 0.5, (1.2 - t) / 0.2, 1.0))
    ahead = 0.1 * min(max((t - 1.2) / 0.4, 0.0), 1.0)
    out = {}
    for name, (x, y) in CORNERS.items():
        toe_x = 0.15
        # rotation about the toe edge (x = toe_x): the toe corners stay, the heel ones lift
        dx, dz = (x - toe_x) * math.cos(pitch), -(x - toe_x) * math.sin(pitch)
        out[f"r_c_{name}"] = [toe_x + dx + ahead, -0.2 + y, dz]
    return out


def _forces(k: int) -> tuple[float, float]:
    t = k * DT
    right = 0.0 if 1.2 <= t < 1.6 else 400.0
    return 450.0, right


def write_log(path: Path) -> None:
    with RunLogger(path) as log:
        log.metadata("robot", {"mass": str(MASS)})
        log.attach("robot.yaml", ROBOT_YAML.encode(), "application/yaml")
        turn = [0.0, 0.0, math.sin(YAW / 2), math.cos(YAW / 2)]
        for k in range(TICKS):
            t = k * DT
            left, right = _forces(k)
            log.log("/sensors/foot_ft", t, {"sensors": [
                {"name": "l_foot", "upward_force": left},
                {"name": "r_foot", "upward_force": right}]})
            if k % 20 == 0:
                frames = [("world", "l_foot", _left(t), turn)]
                frames += [("l_foot", f"l_c_{c}", [x, y, 0.0], [0.0, 0.0, 0.0, 1.0])
                           for c, (x, y) in CORNERS.items()]
                frames += [("world", name, p, [0.0, 0.0, 0.0, 1.0])
                           for name, p in _right_corners(t).items()]
                log.log_tf(t, frames)


@pytest.fixture(scope="module")
def log_path(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("slides") / "run.mcap"
    write_log(path)
    return path


def test_tf_chains_are_resolved_to_world_positions(log_path: Path) -> None:
    run = load_run(log_path)
    corner = run.frame_positions["l_c_fl"]
    assert len(corner) == 101  # every 20 ms over 2 s
    # (0.15, 0.05) in a link turned 90 degrees at (0, 0.2): (-0.05, 0.35) in the world
    np.testing.assert_allclose(corner.v[0], [-0.05, 0.35, 0.0], atol=1e-6)
    np.testing.assert_allclose(corner.v[-1], [-0.05, 0.38, 0.0], atol=1e-6)


def test_a_loaded_foot_that_slides_is_found_and_a_roll_or_a_swing_is_not(log_path: Path) -> None:
    slides = foot_slides(load_run(log_path))
    assert len(slides) == 1
    (slide,) = slides
    assert slide.foot == "l_foot"
    assert slide.start_s == pytest.approx(0.0)
    assert slide.distance == pytest.approx(0.03, abs=1e-6)
    assert slide.end_s == pytest.approx(1.0)
    # 1 cm of the 3 cm slide is reached a third of the way, at 0.667 s: the next /tf sample
    assert slide.first_s == pytest.approx(0.68)
    assert slide.min_force == pytest.approx(450.0)


def test_the_replay_summary_lists_the_slide_among_its_findings(log_path: Path) -> None:
    summary = summarize(log_path)
    assert [s["foot"] for s in summary["foot_slides"]] == ["l_foot"]
    texts = [f["what"] for f in summary["findings"]]
    assert any(text.startswith("l_foot slides while loaded (>= 450 N since 0.000 s): 3.0 cm")
               for text in texts), texts
