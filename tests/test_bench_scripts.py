"""The benchmark scripts still run against today's code (they report, never assert, times).

A benchmark lives outside the package, so nothing else notices when an API it calls changes:
`bench_control_loop.py` once built its executor by hand and fell behind `contactplan run`
(a TypeError, and no vias or collision avoidance). These tests run each script on a tiny
problem and check it finishes and prints its report; the numbers themselves are not judged.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(args: list[str], tmp_path: Path) -> str:
    env = dict(os.environ, CONTACTPLAN_CACHE=str(tmp_path / "cache"), OPENBLAS_NUM_THREADS="1")
    result = subprocess.run([sys.executable, *args], cwd=ROOT, env=env, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-4000:]
    return result.stdout


def test_control_loop_bench_runs_the_executor_that_contactplan_run_builds(
        tmp_path: Path) -> None:
    out = _run(["bench/bench_control_loop.py", "tests/data/seated_foot_out.yaml",
                "--seconds", "0.05"], tmp_path)
    for section in ("1. executor + logging", "2. executor, no logging", "3. bare PD loop",
                    "QP p99", "real-time factor"):
        assert section in out, out


@pytest.mark.parametrize("args", [
    ["bench/bench_emulator.py", "--seconds", "0.05"],
    ["bench/bench_value_iteration.py", "--layers", "2", "--nodes", "10"],
])
def test_small_benches_finish(args: list[str], tmp_path: Path) -> None:
    assert _run(args, tmp_path).strip()


def test_planner_settings_reach_the_planned_copy(tmp_path: Path) -> None:
    """`--planner KEY=VALUE` plans a copy of the task with that `planner:` setting (robot and
    environment paths resolved), and the squat plan finishes with it."""
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        from bench_plan import planner_settings, with_samples
    finally:
        sys.path.pop(0)
    from contactplan.spec.project import load_task

    task = ROOT / "tests" / "data" / "squat_task.yaml"
    settings = planner_settings(["warm_start=false", "cost_tolerance=0"])
    copy = with_samples(task, None, tmp_path, settings)
    planner = load_task(copy).task.planner
    assert (planner.warm_start, planner.cost_tolerance) == (False, 0.0)
    assert load_task(task).task.planner.warm_start  # the task itself is left as it is
    out = _run(["bench/bench_plan.py", str(task), "--workers", "1", "--repeat", "1",
                "--skip-value-iteration", "--planner", "warm_start=false"], tmp_path)
    assert "plan squat_task" in out, out


def test_replay_bench_reads_a_log(tmp_path: Path) -> None:
    sys.path.insert(0, str(ROOT / "tests"))
    try:
        from test_unplanned_contacts import write_log
    finally:
        sys.path.pop(0)
    log = tmp_path / "run.mcap"
    write_log(log)
    out = _run(["bench/bench_replay.py", str(log), "--repeat", "1"], tmp_path)
    assert "load_run" in out and "summarize_run" in out, out
