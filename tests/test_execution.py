"""End to end on the emulator: plan, execute, log, judge — with checks from the log alone."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from contactplan.cli import app
from contactplan.log.reader import read_messages

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "tests" / "data" / "squat_task.yaml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, int]:
    out = tmp_path_factory.mktemp("run")
    result = CliRunner().invoke(app, ["run", str(TASK), "-o", str(out), "--json"])
    return out, json.loads(result.stdout), result.exit_code


def test_step_up_task_succeeds_on_the_emulator(run_dir: tuple[Path, dict, int]) -> None:
    out, summary, code = run_dir
    assert code == 0, summary
    assert summary["success"], summary["reason"]
    assert summary["phases_entered"] == ["stand", "foot_on_step"]
    assert (out / "run.mcap").is_file() and (out / "plan.json").is_file()


def test_log_truth_shows_the_robot_ended_on_both_surfaces(run_dir: tuple[Path, dict, int]) -> None:
    out, _, _ = run_dir
    last = None
    heights = []
    for _, _, message in read_messages(out / "run.mcap", topics=["/contacts/truth"]):
        last = message
    for _, _, message in read_messages(out / "run.mcap", topics=["/truth/base"]):
        heights.append(message["position"][2])
    assert last is not None
    touching = {(c["link"], c["body"]) for c in last["contacts"] if c["normal_force"] > 1.0}
    assert ("l_foot", "ground") in touching and ("r_foot", "step") in touching
    # a floating base held only by contacts: the pelvis height really moved during the run
    assert np.ptp(heights) > 0.001
    assert min(heights) > 0.7


def test_log_has_every_contract_topic(run_dir: tuple[Path, dict, int]) -> None:
    out, _, _ = run_dir
    topics = {topic for topic, _, _ in read_messages(out / "run.mcap")}
    for topic in ("/truth/base", "/estimate/base", "/desired/base", "/joint_states",
                  "/joint_commands", "/contacts/truth", "/sensors/foot_ft", "/phase", "/tf",
                  "/run/summary"):
        assert topic in topics


def test_controller_never_imports_the_emulator() -> None:
    for path in (ROOT / "contactplan" / "control").glob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert not name.startswith(("pybullet", "contactplan.emulator")), (path, name)
