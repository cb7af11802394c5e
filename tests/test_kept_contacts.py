"""A foot kept through a transition may not slide between the two planned poses."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from contactplan.plan.kept import disconnect_slides, kept_contacts
from contactplan.spec.project import load_task

DATA = Path(__file__).parent / "data"


def test_kept_contacts_are_feet_the_transition_leaves_in_place() -> None:
    task = load_task(DATA / "seated_foot_out.yaml").task
    # sit -> right_foot_out swings r_foot: only l_foot is kept (wrists and hip are points)
    assert kept_contacts(task, 0) == ["l_foot"]


def test_pairs_that_slide_a_kept_foot_are_disconnected() -> None:
    rng = np.random.default_rng(3)
    cost = rng.uniform(1.0, 2.0, size=(3, 2))
    a = np.array([[[0.0, 0.0, 0.0]], [[0.10, 0.0, 0.0]], [[0.0, 0.025, 0.0]]])
    b = np.array([[[0.0, 0.0, 0.0]], [[0.0, 0.0, 0.05]]])
    out = disconnect_slides(cost, a, b, tolerance=0.03)
    moved = np.linalg.norm(a[:, None, 0] - b[None, :, 0], axis=-1)
    assert np.array_equal(np.isinf(out), moved > 0.03)
    assert np.array_equal(out[np.isfinite(out)], cost[moved <= 0.03])
    assert np.isfinite(cost).all()  # the input is left alone


def test_no_kept_points_leaves_costs_unchanged() -> None:
    cost = np.ones((2, 2))
    empty = np.zeros((2, 0, 3))
    assert np.array_equal(disconnect_slides(cost, empty, empty, 0.01), cost)


def test_plan_without_a_connected_sequence_names_the_transition(tmp_path: Path) -> None:
    """A kept foot placed 5 cm apart in the two phases is a slide: exit 1 and a diagnosis."""
    import subprocess
    import sys

    text = (DATA / "squat_task.yaml").read_text()
    text = text.replace("robot: ../../robots/atlas/robot.yaml",
                        f"robot: {(DATA / '../../robots/atlas/robot.yaml').resolve()}")
    text = text.replace("environment: flat_ground.yaml",
                        f"environment: {(DATA / 'flat_ground.yaml').resolve()}")
    first, second = text.split("  - name: foot_on_step", 1)
    moved = "{point: l_foot, surface: ground.top, kind: planar, at: [0.0, 0.12], yaw: 0.0}"
    assert moved in second
    text = first + "  - name: foot_on_step" + second.replace(moved, moved.replace("0.12", "0.17"))
    task = tmp_path / "squat.yaml"
    task.write_text(text)
    done = subprocess.run(
        [sys.executable, "-c", "from contactplan.cli import app; app()", "plan", str(task),
         "-o", str(tmp_path / "out"), "--workers", "1"],
        capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    assert "transition 'stand' -> 'foot_on_step'" in done.stderr
    assert "kept contact (l_foot)" in done.stderr
    assert "Traceback" not in done.stderr

