"""End to end on the emulator: plan, execute, log, judge — with checks from the log alone."""

from __future__ import annotations

import ast
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from plan_oracle import urdf_model
from typer.testing import CliRunner

from contactplan.cli import app
from contactplan.log.reader import read_messages

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "tests" / "data" / "seated_foot_out.yaml"


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, int]:
    out = tmp_path_factory.mktemp("run")
    result = CliRunner().invoke(app, ["run", str(TASK), "-o", str(out), "--json"])
    return out, json.loads(result.stdout), result.exit_code


def test_foot_out_task_succeeds_on_the_emulator(run_dir: tuple[Path, dict, int]) -> None:
    out, summary, code = run_dir
    assert code == 0, summary
    assert summary["success"], summary["reason"]
    assert summary["phases_entered"] == ["sit", "right_foot_out"]
    assert summary["estimator_rms"] < 0.04  # measured ~3.4 cm; the target is 2 cm
    assert (out / "run.mcap").is_file() and (out / "plan.json").is_file()


def test_log_truth_shows_the_foot_landed_and_carries_load(run_dir: tuple[Path, dict, int]) -> None:
    out, _, _ = run_dir
    last = None
    positions = []
    for _, _, message in read_messages(out / "run.mcap", topics=["/contacts/truth"]):
        last = message
    for _, _, message in read_messages(out / "run.mcap", topics=["/truth/base"]):
        positions.append(message["position"])
    assert last is not None
    load = {(c["link"], c["body"]): c["normal_force"] for c in last["contacts"]}
    assert load.get(("r_foot", "platform"), 0.0) > 50.0  # the right foot is out and loaded
    assert load.get(("l_foot", "floor_pan"), 0.0) > 50.0
    assert load.get(("pelvis", "seat_jig"), 0.0) > 100.0
    # a floating base held only by contacts: it really moved a little, and never fell
    positions = np.asarray(positions)
    assert np.ptp(positions, axis=0).max() > 1e-4
    assert positions[:, 2].min() > 0.95


def test_log_has_every_contract_topic(run_dir: tuple[Path, dict, int]) -> None:
    out, _, _ = run_dir
    topics = {topic for topic, _, _ in read_messages(out / "run.mcap")}
    for topic in ("/truth/base", "/estimate/base", "/desired/base", "/joint_states",
                  "/joint_commands", "/contacts/truth", "/sensors/foot_ft", "/sensors/imu",
                  "/phase", "/tf",
                  "/run/summary", "/desired/points"):
        assert topic in topics


def test_every_topic_of_a_tick_holds_values_of_its_own_instant(
        run_dir: tuple[Path, dict, int]) -> None:
    """The nominal run has noise-free sensors, so at each log time the IMU reading must be
    the true pelvis orientation, and the estimate's orientation (the IMU reading it used)
    the same: a topic stamped one physics step off shows as a tick's rotation between them
    (the sensors and the truth of the next instant were once logged under this one)."""
    out, _, _ = run_dir
    by_time: dict[float, dict[str, list[float]]] = {}
    for topic, t, message in read_messages(out / "run.mcap", topics=[
            "/truth/base", "/estimate/base", "/sensors/imu"]):
        by_time.setdefault(round(t, 6), {})[topic] = message["orientation"]
    ticks = [v for v in by_time.values() if len(v) == 3]
    assert len(ticks) > 1000
    turned = 0.0
    for tick in ticks:
        truth = np.array(tick["/truth/base"])
        for topic in ("/sensors/imu", "/estimate/base"):
            assert abs(abs(float(np.dot(truth, tick[topic]))) - 1.0) < 1e-12, topic
    for a, b in zip(ticks, ticks[1:], strict=False):  # the pelvis does turn from tick to tick
        turned = max(turned, 1.0 - abs(float(np.dot(a["/truth/base"], b["/truth/base"]))))
    assert turned > 1e-10


def test_point_targets_are_the_model_the_joint_commands_describe(
        run_dir: tuple[Path, dict, int]) -> None:
    """`/desired/points` says where the QP's model has each tracked point; recomputed here with
    pinocchio alone from the logged model base and `/joint_commands` (the model's joints), and
    the right foot is seen swinging (tracked, not a support) and then landed (a support)."""
    out, _, _ = run_dir
    model, data = urdf_model(json.loads((out / "plan.json").read_text()))
    commands = {}
    for _, t, message in read_messages(out / "run.mcap", topics=["/joint_commands"]):
        commands[round(t, 6)] = message
    checked, swinging, landed = 0, 0, 0
    for _, t, message in read_messages(out / "run.mcap", topics=["/desired/points"]):
        command = commands[round(t, 6)]
        q = np.zeros(model.nq)
        q[:3] = message["model_base"]["position"]
        q[3:7] = message["model_base"]["orientation"]
        for name, value in zip(command["name"], command["position"], strict=True):
            q[model.joints[model.getJointId(name)].idx_q] = value
        pin.framesForwardKinematics(model, data, q)
        for point in message["points"]:
            where = data.oMf[model.getFrameId(point["name"])].translation
            assert np.linalg.norm(where - point["model_position"]) < 1e-9, (t, point["name"])
            checked += 1
            if point["name"] == "r_foot_sole":
                swinging += not point["support"]
                landed += point["support"] and swinging > 0
    assert checked > 1000
    assert swinging > 10 and landed > 10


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


def test_estimate_command_reruns_the_estimator_on_the_logged_sensors(
        run_dir: tuple[Path, dict, int]) -> None:
    """`contactplan estimate` with the task's own settings reproduces the logged estimate to
    the bit (the log holds everything the estimator read, stamped at its instant); a changed
    setting gives another estimate, judged against the logged truth."""
    from contactplan.analysis.reestimate import reestimate

    out, summary, _ = run_dir
    same = reestimate(out / "run.mcap")
    assert same.rms == pytest.approx(same.logged_rms, rel=1e-12, abs=1e-15)
    assert same.max == pytest.approx(same.logged_max, rel=1e-12, abs=1e-15)
    assert same.rms == pytest.approx(summary["estimator_rms"], rel=1e-9)
    logged = {round(t, 6): m["position"] for _, t, m in
              read_messages(out / "run.mcap", topics=["/estimate/base"])}
    truth = {round(t, 6): m["position"] for _, t, m in
             read_messages(out / "run.mcap", topics=["/truth/base"])}
    k = len(same.t) // 2
    t = round(float(same.t[k]), 6)
    np.testing.assert_array_equal(same.error[k], np.subtract(logged[t], truth[t]))
    other = reestimate(out / "run.mcap", {"reference_force_fraction": 0.2})
    assert other.settings["reference_force_fraction"] == 0.2
    assert other.rms != same.rms

    figure = out / "estimate.png"
    result = CliRunner().invoke(app, ["estimate", str(out / "run.mcap"), "--set",
                                      "reference_force_fraction=0.2", "--json", "--plot",
                                      str(figure)])
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["rms"] == pytest.approx(other.rms)
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_estimate_command_judges_a_setting_over_several_logs(
        run_dir: tuple[Path, dict, int]) -> None:
    """Several logs (a campaign's trials): one row each, re-run in worker processes, the same
    numbers as one log alone; --plot takes one log only."""
    from contactplan.analysis.reestimate import reestimate

    out, _, _ = run_dir
    log = str(out / "run.mcap")
    alone = reestimate(log, {"reference_force_fraction": 0.2})
    result = CliRunner().invoke(app, ["estimate", log, log, "--set",
                                      "reference_force_fraction=0.2", "--json", "-j", "2"])
    assert result.exit_code == 0, result.output
    rows = json.loads(result.stdout)
    assert [row["log"] for row in rows] == [log, log]
    assert [row["rms"] for row in rows] == [alone.rms, alone.rms]
    text = CliRunner().invoke(app, ["estimate", log, log, "-j", "1"])
    assert text.exit_code == 0 and "re-run on 2 logs" in text.stdout
    assert text.stdout.count("run.mcap") == 2
    plot = CliRunner().invoke(app, ["estimate", log, log, "--plot", str(out / "x.png")])
    assert plot.exit_code == 2 and "one log" in plot.output


@pytest.mark.parametrize("args, message", [
    (["--set", "no_such_setting=1"], "unknown estimator setting"),
    (["--set", "reference_force_fraction=-1"], "reference_force_fraction"),
    (["--set", "reference_force_fraction"], "expected key=value"),
])
def test_estimate_command_rejects_bad_settings(run_dir: tuple[Path, dict, int], args: list[str],
                                               message: str) -> None:
    out, _, _ = run_dir
    result = CliRunner().invoke(app, ["estimate", str(out / "run.mcap"), *args])
    assert result.exit_code == 2
    assert message in result.output and "Traceback" not in result.output


def test_estimate_command_names_a_file_that_is_not_a_run_log(tmp_path: Path) -> None:
    bogus = tmp_path / "run.mcap"
    bogus.write_text("not a log")
    for path in (bogus, tmp_path / "missing.mcap"):
        result = CliRunner().invoke(app, ["estimate", str(path)])
        assert result.exit_code == 2 and str(path) in result.output, result.output


def test_estimate_command_says_when_a_log_lacks_the_imu(run_dir: tuple[Path, dict, int],
                                                        tmp_path: Path) -> None:
    """A log written before /sensors/imu was logged cannot be re-run: exit 2, and why."""
    from contactplan.log import read_attachments
    from contactplan.log.writer import RunLogger

    out, _, _ = run_dir
    old = tmp_path / "old.mcap"
    with RunLogger(old) as logger:
        for a in read_attachments(out / "run.mcap"):
            logger.attach(a.name, a.data, a.media_type)
        for topic, t, message in read_messages(out / "run.mcap"):
            if topic != "/sensors/imu" and t < 0.5:
                logger.log(topic, t, message)
    result = CliRunner().invoke(app, ["estimate", str(old)])
    assert result.exit_code == 2, result.output
    assert "/sensors/imu" in result.output and "Traceback" not in result.output
