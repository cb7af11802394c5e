"""`--plan FILE` is checked against the task's robot before anything runs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from contactplan.plan.planfile import PLAN_FORMAT

DATA = Path(__file__).parent / "data"


def test_a_plan_for_another_robot_is_refused_by_run_and_campaign(tmp_path: Path) -> None:
    """`--plan FILE` made for other joints: exit 2 with one line, from both commands."""
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"format": PLAN_FORMAT, "joint_names": ["not_a_joint"]}))
    for command in (["run"], ["campaign", "--trials", "1"]):
        done = subprocess.run(
            [sys.executable, "-c", "from contactplan.cli import app; app()", *command,
             str(DATA / "seated_foot_out.yaml"), "--plan", str(plan), "-o", str(tmp_path / "o")],
            capture_output=True, text=True, timeout=120)
        assert done.returncode == 2, (command, done.stderr)
        assert "the plan is for another robot" in done.stderr
        assert "Traceback" not in done.stderr
