"""`contactplan replay`: summary numbers, figures, interrupted and foreign files.

The oracle is a synthetic run written with `RunLogger` (the log format is the contract) whose
every number is known by construction: a 3 s, 1 kHz run of a six-joint biped with three
phases (the last one aborted) and a fall after the abort; the controller's desired pelvis is
1 cm ahead of the truth in x throughout; the estimator is off by a known, constant vector in
each phase; contacts appear and vanish at known samples (one 40 ms flicker that must merge, one
50 ms gap that must not); each joint's effort peaks at a known fraction of its limit.
"""

from __future__ import annotations

import json
import math
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.image import imread
from mcap.writer import Writer

from contactplan.analysis.plots import FIGURES
from contactplan.analysis.replay import replay
from contactplan.analysis.rundata import NotARunLog, PhaseEvent
from contactplan.analysis.summary import phase_timeline, summarize
from contactplan.log import RunLogger, inspect_log, read_messages

DT = 1e-3
N_TICKS = 3001  # t = 0.000 ... 3.000 s
END_S = 3.0
# phase, enter tick, end tick, end event, reason
PHASES = [
    ("sit", 0, 1000, "exit", "r_foot_force_above 200"),
    ("stand", 1000, 2200, "exit", "pelvis_height_above 0.85"),
    ("step", 2200, 2900, "abort", "timeout 0.7 s"),
]
SUMMARY_REASON = "phase 'step' aborted: timeout 0.7 s"
DESIRED_AHEAD = np.array([0.01, 0.0, 0.0])  # desired - truth, every tick
# estimate - truth in each phase visit, and after the abort (the robot falls)
ESTIMATE_ERROR = [
    np.array([0.0, 0.0, 0.002]),
    np.array([0.0, 0.003, 0.004]),
    np.array([-0.02, 0.0, 0.0]),
]
AFTER_ABORT_ERROR = np.array([0.0, 0.0, 0.05])
PHASE_TICKS = [b - a for _, a, b, _, _ in PHASES]  # samples of each phase: 1000, 1200, 700
AFTER_TICKS = N_TICKS - PHASES[-1][2]  # 101

SIDES = ("l", "r")
JOINTS = [f"{s}_{j}" for s in SIDES for j in ("hip_y", "knee_y", "ankle_y")]
LIMITS = {
    "l_hip_y": 200.0,
    "l_knee_y": 300.0,
    "l_ankle_y": 100.0,
    "r_hip_y": 200.0,
    "r_knee_y": 300.0,
    "r_ankle_y": 100.0,
}
PEAK_RATIO = {
    "l_hip_y": 0.5,
    "l_knee_y": 0.9,
    "l_ankle_y": 0.3,
    "r_hip_y": 0.6,
    "r_knee_y": 1.0,
    "r_ankle_y": 0.2,
}
PEAK_TICKS = {name: (500, 600) for name in JOINTS} | {"r_knee_y": (2500, 2600)}
COMMAND_OFFSET = {name: 0.001 * (j + 1) for j, name in enumerate(JOINTS)}  # rad

FLAT_GROUND = Path(__file__).parent / "data" / "flat_ground.yaml"


# --- the synthetic robot and run ---------------------------------------------------------------


def _inertial(mass: float) -> str:
    i = 0.01 * mass
    return (
        f'<inertial><mass value="{mass}"/>'
        f'<inertia ixx="{i}" ixy="0" ixz="0" iyy="{i}" iyz="0" izz="{i}"/></inertial>'
    )


def biped_urdf(limit_scale: float = 1.0) -> str:
    """Pelvis box and two three-joint legs of primitive shapes (no meshes)."""
    parts = [
        '<?xml version="1.0"?><robot name="biped">',
        f'<link name="pelvis">{_inertial(10)}<visual><geometry><box size="0.25 0.3 0.15"/>'
        "</geometry></visual></link>",
    ]
    for side, y in (("l", 0.1), ("r", -0.1)):
        chain = [
            ("hip_y", "pelvis", f"{side}_thigh", f"0 {y} -0.08"),
            ("knee_y", f"{side}_thigh", f"{side}_shin", "0 0 -0.25"),
            ("ankle_y", f"{side}_shin", f"{side}_foot", "0 0 -0.25"),
        ]
        for joint, parent, child, origin in chain:
            name = f"{side}_{joint}"
            shape = (
                '<box size="0.2 0.1 0.04"/>'
                if child.endswith("foot")
                else '<cylinder radius="0.04" length="0.25"/>'
            )
            offset = "0 0 -0.02" if child.endswith("foot") else "0 0 -0.125"
            parts.append(
                f'<link name="{child}">{_inertial(2)}<visual><origin xyz="{offset}"/>'
                f"<geometry>{shape}</geometry></visual></link>"
                f'<joint name="{name}" type="revolute"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="{origin}"/><axis xyz="0 1 0"/>'
                f'<limit lower="-2" upper="2" effort="{LIMITS[name] * limit_scale}" '
                'velocity="10"/></joint>'
            )
    parts.append("</robot>")
    return "".join(parts)


def _phase_index(k: int) -> int | None:
    for i, (_, a, b, _, _) in enumerate(PHASES):
        if a <= k < b:
            return i
    return None


def _truth(k: int) -> tuple[list[float], list[float]]:
    t = k * DT
    rise = min(max((t - 1.0) / 1.2, 0.0), 1.0)
    z = 0.55 + 0.3 * (3 * rise**2 - 2 * rise**3)
    fall = max(t - 2.9, 0.0)
    z -= 2.0 * fall
    pitch = 3.0 * fall
    return [0.05 * t, 0.0, z], [0.0, math.sin(pitch / 2), 0.0, math.cos(pitch / 2)]


def _foot_forces(k: int) -> tuple[float, float]:
    if k < 1000:
        return 150.0, 150.0
    if k < 2200:
        return 400.0, 400.0
    if k < 2600:
        return 800.0, 0.0
    if k < 2900:
        return 400.0, 400.0
    return 400.0 * max(0.0, 1 - (k - 2900) / 50), 0.0


def _contacts(k: int) -> list[dict[str, Any]]:
    """Ground truth at 100 Hz: known intervals, a 40 ms flicker and an exact 50 ms gap."""
    x = 0.05 * k * DT
    left, right = _foot_forces(k)
    out = []
    if k < 1000:
        out.append({"link": "pelvis", "body": "seat", "normal_force": 500.0})
    if k not in (1500, 1510, 1520):  # seen at 1.49 s and 1.53 s: one contact
        out.append(
            {
                "link": "l_foot",
                "body": "ground",
                "normal_force": max(left, 1.0),
                "position": [x, 0.1, 0.0],
                "points": 4,
            }
        )
    if k < 2200 or 2600 <= k <= 2750 or k >= 2800:  # 2.75 s -> 2.80 s: exactly 50 ms, split
        out.append(
            {
                "link": "r_foot",
                "body": "ground",
                "normal_force": max(right, 1.0),
                "position": [x + 0.2 * (k >= 2600), -0.1, 0.0],
                "points": 4,
            }
        )
    if 2850 <= k <= 2950:
        out.append({"link": "l_knee", "body": "dash", "normal_force": 80.0})
    return out


def _joints(k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = k * DT
    j = np.arange(len(JOINTS))
    q = 0.2 * np.sin(t + j)
    dq = 0.2 * np.cos(t + j)
    effort = []
    for name in JOINTS:
        a, b = PEAK_TICKS[name]
        level = PEAK_RATIO[name] * (1.0 if a <= k < b else 0.3) * LIMITS[name]
        effort.append(-level if "knee" in name else level)
    return q, dq, np.array(effort)


SWING_TICKS = 1000
SWING_ERROR = [0.03, 0.0, 0.04]  # m, model minus target while the foot swings
LANDED_ERROR = [0.001, 0.0, 0.0]


def write_synthetic_run(
    path: Path,
    *,
    n_ticks: int = N_TICKS,
    run_summary: bool = True,
    limits_metadata: str | None = "object",
    urdf: bool = True,
    validate: bool = False,
) -> None:
    """The synthetic run; `n_ticks` shortens it, `run_summary=False` leaves out /run/summary
    (a run that crashed with the logger still finishing the file). `limits_metadata`: effort
    limits in metadata as a JSON "object", as a "list" with `joint_names`, or None (absent)."""
    with RunLogger(path, validate=validate) as log:
        log.metadata("run", {"command": "contactplan run tasks/synthetic.yaml", "seed": "0"})
        if limits_metadata == "object":
            log.metadata("robot", {"name": "biped", "effort_limits": json.dumps(LIMITS)})
        elif limits_metadata == "list":  # in an order of its own, given by joint_names
            names = sorted(LIMITS)
            limits = [LIMITS[n] for n in names]
            log.metadata(
                "robot", {"joint_names": json.dumps(names), "effort_limits": json.dumps(limits)}
            )
        task = b"name: synthetic\nphases: []\nview: {yaw: 60.0, pitch: -10.0, distance: 2.0}\n"
        log.attach("task.yaml", task, "application/yaml")
        if urdf:  # limits twice those of the metadata: which source was used is visible
            log.attach("robot.urdf", biped_urdf(limit_scale=2.0).encode(), "application/xml")
        log.attach("flat_ground.yaml", FLAT_GROUND.read_bytes(), "application/yaml")
        for k in range(n_ticks):
            t = k * DT
            for name, a, b, event, reason in PHASES:
                if k == b:
                    log.phase(t, name, event, reason)
                if k == a:
                    log.phase(t, name, "enter", "")
            position, orientation = _truth(k)
            i = _phase_index(k)
            est_error = AFTER_ABORT_ERROR if i is None else ESTIMATE_ERROR[i]
            q, dq, effort = _joints(k)
            offsets = np.array([COMMAND_OFFSET[n] for n in JOINTS])
            anchor = [0.05 * t, 0.1, 0.0] if k < 2600 else [0.05 * 2.6 + 0.2, -0.1, 0.0]
            log.log(
                "/truth/base",
                t,
                {
                    "position": position,
                    "orientation": orientation,
                    "linear_velocity": [0.05, 0.0, 0.0],
                },
            )
            log.log(
                "/estimate/base",
                t,
                {
                    "position": np.add(position, est_error),
                    "linear_velocity": [0.05, 0.0, 0.0],
                    "reference_point": anchor,
                },
            )
            log.log("/desired/base", t, {"position": np.add(position, DESIRED_AHEAD)})
            log.log(
                "/joint_states",
                t,
                {"name": JOINTS, "position": q, "velocity": dq, "effort": effort},
            )
            log.log(
                "/joint_commands",
                t,
                {"name": JOINTS, "position": q + offsets, "velocity": dq, "effort": effort},
            )
            left, right = _foot_forces(k)
            log.log(
                "/sensors/foot_ft",
                t,
                {
                    "sensors": [
                        {"name": "l_foot", "upward_force": left},
                        {"name": "r_foot", "upward_force": right},
                    ]
                },
            )
            if k % 10 == 0:
                log.log("/contacts/truth", t, {"contacts": _contacts(k)})
            if k % 10 == 5:  # the QP model's swing foot: 5 cm off while moving, 1 mm once down
                moving = k < SWING_TICKS
                target = [0.3, -0.5, 0.45]
                log.log("/desired/points", t, {
                    "model_base": {"position": position, "orientation": orientation},
                    "points": [{"name": "r_foot_sole", "position": target,
                                "velocity": [0.0, -0.1, 0.0] if moving else [0.0, 0.0, 0.0],
                                "model_position": np.add(target, SWING_ERROR if moving
                                                         else LANDED_ERROR),
                                "support": not moving}]})
            if k % 20 == 0:
                frames = [("world", "pelvis", position, orientation)]
                for s, y in (("l", 0.1), ("r", -0.1)):
                    frames += [
                        ("pelvis", f"{s}_thigh", [0, y, -0.08], [0, 0, 0, 1]),
                        (f"{s}_thigh", f"{s}_shin", [0, 0, -0.25], [0, 0, 0, 1]),
                        (f"{s}_shin", f"{s}_foot", [0, 0, -0.25], [0, 0, 0, 1]),
                    ]
                log.log_tf(t, frames)
            if k == 1800:
                log.log("/operator/inputs", t, {"command": "continue", "source": "keyboard"})
        if run_summary:
            log.log(
                "/run/summary",
                END_S,
                {
                    "success": False,
                    "reason": SUMMARY_REASON,
                    "sim_time_s": END_S,
                    "wall_time_s": 1.5,
                    "real_time_factor": 2.0,
                },
            )


@pytest.fixture(scope="module")
def run_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("run") / "run.mcap"
    write_synthetic_run(path)
    return path


@pytest.fixture(scope="module")
def summary(run_log: Path) -> dict[str, Any]:
    return summarize(run_log)


def approx(value: Any) -> Any:
    return pytest.approx(value, rel=1e-9, abs=1e-12)


# --- the numbers -------------------------------------------------------------------------------


def test_the_synthetic_run_follows_the_log_contract(tmp_path: Path) -> None:
    """Every message of the fixture validates against its topic's schema (a shorter copy)."""
    write_synthetic_run(tmp_path / "short.mcap", n_ticks=60, validate=True)


def test_outcome_and_phase_timeline(summary: dict[str, Any]) -> None:
    assert summary["success"] is False and summary["reason"] == SUMMARY_REASON
    assert summary["sim_time_s"] == 3.0 and summary["wall_time_s"] == 1.5
    assert summary["real_time_factor"] == 2.0
    got = [
        (p["phase"], p["start_s"], p["end_s"], p["result"], p["reason"]) for p in summary["phases"]
    ]
    want = [(n, a * DT, b * DT, e, r) for n, a, b, e, r in PHASES]
    assert got == [(n, approx(a), approx(b), e, r) for n, a, b, e, r in want]
    durations = [p["duration_s"] for p in summary["phases"]]
    assert durations == approx([1.0, 1.2, 0.7])
    assert summary["log"]["status"] == "finished" and summary["log"]["malformed"] == {}
    assert summary["log"]["topics"]["/truth/base"] == N_TICKS
    assert summary["log"]["attachments"] == ["task.yaml", "robot.urdf", "flat_ground.yaml"]


def test_pelvis_tracking_and_estimator_errors(summary: dict[str, Any]) -> None:
    tracking = summary["tracking"]["desired_vs_truth"]
    overall = tracking["overall"]
    assert overall["samples"] == N_TICKS
    assert overall["rms_m"] == approx([0.01, 0.0, 0.0])
    assert overall["rms_norm_m"] == approx(0.01) and overall["max_norm_m"] == approx(0.01)
    for phase, n in zip(tracking["per_phase"], PHASE_TICKS, strict=True):
        assert phase["samples"] == n and phase["rms_norm_m"] == approx(0.01)

    estimate = summary["tracking"]["estimate_vs_truth"]
    for phase, n, error in zip(estimate["per_phase"], PHASE_TICKS, ESTIMATE_ERROR, strict=True):
        assert phase["samples"] == n
        assert phase["rms_m"] == approx(np.abs(error).tolist())
        assert phase["mean_m"] == approx(error.tolist())
        assert phase["rms_norm_m"] == approx(float(np.linalg.norm(error)))
        assert phase["max_norm_m"] == approx(float(np.linalg.norm(error)))
    # Overall: the per-sample mean square over the phases and the 101 samples after the abort.
    counts = [*PHASE_TICKS, AFTER_TICKS]
    errors = [*ESTIMATE_ERROR, AFTER_ABORT_ERROR]
    mean_square = sum(n * e**2 for n, e in zip(counts, errors, strict=True)) / N_TICKS
    overall = estimate["overall"]
    assert overall["samples"] == N_TICKS
    assert overall["rms_m"] == approx(np.sqrt(mean_square).tolist())
    assert overall["rms_norm_m"] == approx(math.sqrt(mean_square.sum()))
    assert overall["max_norm_m"] == approx(0.05) and overall["max_time_s"] == approx(2.9)


def test_point_tracking_splits_moving_from_supporting(summary: dict[str, Any]) -> None:
    foot = summary["tracking"]["points_model_vs_target"]["r_foot_sole"]
    moving, support = foot["moving"], foot["support"]
    assert moving["samples"] == SWING_TICKS // 10
    assert moving["max_norm_m"] == approx(0.05) and moving["rms_norm_m"] == approx(0.05)
    assert moving["mean_m"] == approx(SWING_ERROR)
    assert support["samples"] == (N_TICKS - SWING_TICKS) // 10
    assert support["rms_norm_m"] == approx(0.001)


def test_contact_timeline_merges_short_gaps_only(summary: dict[str, Any]) -> None:
    got = [(c["link"], c["body"], c["start_s"], c["end_s"]) for c in summary["contacts"]]
    want = [
        ("l_foot", "ground", 0.0, 3.0),  # the 40 ms flicker at 1.50-1.52 s is merged
        ("pelvis", "seat", 0.0, 0.99),
        ("r_foot", "ground", 0.0, 2.19),
        ("r_foot", "ground", 2.6, 2.75),
        ("r_foot", "ground", 2.8, 3.0),  # a gap of exactly 50 ms is not merged
        ("l_knee", "dash", 2.85, 2.95),
    ]
    assert got == [(link, body, approx(a), approx(b)) for link, body, a, b in want]
    by = {(c["link"], c["start_s"]): c for c in summary["contacts"]}
    assert by[("l_foot", 0.0)]["peak_force_n"] == 800.0
    assert by[("l_foot", 0.0)]["samples"] == 301 - 3 and by[("l_foot", 0.0)]["at_log_end"]
    assert by[("pelvis", 0.0)]["mean_force_n"] == 500.0 and not by[("pelvis", 0.0)]["at_log_end"]


def test_torque_ratios_from_metadata_limits(summary: dict[str, Any]) -> None:
    torque = summary["torque"]
    assert torque["limits_source"] == "metadata robot.effort_limits"
    for name in JOINTS:
        entry = torque["joints"][name]
        assert entry["limit"] == LIMITS[name]
        assert entry["peak_ratio"] == approx(PEAK_RATIO[name])
        assert entry["peak_time_s"] == approx(PEAK_TICKS[name][0] * DT)
    assert torque["peak_joint"] == "r_knee_y" and torque["peak_ratio"] == approx(1.0)
    assert torque["at_limit"] == ["r_knee_y"]
    assert torque["joints"]["r_knee_y"]["time_at_limit_s"] == approx(0.1)
    joints = summary["joint_tracking"]["joints"]
    for name in JOINTS:
        assert joints[name]["rms"] == approx(COMMAND_OFFSET[name])
    assert summary["joint_tracking"]["worst_joint"] == "r_ankle_y"


def test_a_phase_ended_without_its_enter_event_starts_at_the_previous_boundary() -> None:
    """A state machine that starts in its first phase may log only that phase's exit."""
    events = [
        PhaseEvent(10.958, "stand", "exit", ""),
        PhaseEvent(10.958, "foot_on_step", "enter", ""),
        PhaseEvent(11.958, "foot_on_step", "exit", "behaviour complete"),
        PhaseEvent(12.5, "sit_down", "exit", "done"),
    ]
    got = [
        (p["phase"], p["start_s"], p["end_s"], p["result"])
        for p in phase_timeline(events, log_end_s=13.0, log_start_s=0.0)
    ]
    assert got == [
        ("stand", 0.0, 10.958, "exit"),
        ("foot_on_step", 10.958, 11.958, "exit"),
        ("sit_down", 11.958, 12.5, "exit"),
    ]


def test_operator_inputs_and_findings(summary: dict[str, Any]) -> None:
    assert summary["operator_inputs"] == [
        {"time_s": approx(1.8), "input": {"command": "continue", "source": "keyboard"}}
    ]
    whats = [(f["time_s"], f["what"]) for f in summary["findings"]]
    times = [t for t, _ in whats]
    assert times == sorted(times)
    assert any(t == approx(2.5) and "r_knee_y" in w and "torque limit" in w for t, w in whats)
    assert any(t == approx(2.9) and "'step' aborted: timeout 0.7 s" in w for t, w in whats)
    assert whats[-1] == (approx(3.0), f"run failed: {SUMMARY_REASON}")


def test_limits_fall_back_to_the_urdf_and_their_absence_is_graceful(tmp_path: Path) -> None:
    short = 700  # ticks: enough for the 0.5-0.6 s effort peaks
    write_synthetic_run(tmp_path / "list.mcap", n_ticks=short, limits_metadata="list")
    write_synthetic_run(tmp_path / "urdf.mcap", n_ticks=short, limits_metadata=None)
    write_synthetic_run(
        tmp_path / "bare.mcap", n_ticks=short, run_summary=False, limits_metadata=None, urdf=False
    )
    torque = summarize(tmp_path / "list.mcap")["torque"]
    assert torque["limits_source"] == "metadata robot.effort_limits"
    assert {n: e["limit"] for n, e in torque["joints"].items()} == LIMITS
    torque = summarize(tmp_path / "urdf.mcap")["torque"]
    assert torque["limits_source"] == "attachment robot.urdf"
    assert torque["joints"]["l_knee_y"]["peak_ratio"] == approx(0.45)  # URDF limits are 2x
    bare = summarize(tmp_path / "bare.mcap")
    assert bare["torque"]["limits_source"] is None and bare["torque"]["peak_ratio"] is None
    assert "no URDF attachment" in bare["torque"]["limits_problem"]
    assert bare["torque"]["joints"]["l_knee_y"]["peak_abs_effort"] == approx(270.0)
    assert bare["success"] is False and bare["reason"] == "incomplete log"  # no summary yet
    out = tmp_path / "bare_out"
    assert replay(tmp_path / "bare.mcap", out, False, None) == 0
    assert not (out / "torque_margin.png").exists() and not (out / "phases.png").exists()
    assert (out / "pelvis.png").exists()


# --- the command -------------------------------------------------------------------------------


def _check_png(path: Path, min_coloured: float = 0.03) -> np.ndarray:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path
    image = imread(path)[:, :, :3]
    assert image.shape[0] > 100 and image.shape[1] > 100
    not_white = (image < 0.95).any(axis=2).mean()
    colours = len(np.unique((image * 255).astype(np.uint8).reshape(-1, 3), axis=0))
    assert not_white > min_coloured and colours > 20, (path, not_white, colours)
    return image


def test_replay_prints_json_and_writes_every_figure(
    run_log: Path, summary: dict[str, Any], tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "figures"
    assert replay(run_log, out, True, None) == 0
    printed, errors = capfd.readouterr()
    report = json.loads(printed)  # stdout holds the JSON and nothing else (PyBullet is quiet)
    outputs = report.pop("outputs")
    assert report == json.loads(json.dumps(summary))
    assert outputs["skipped"] == {} and sorted(outputs["figures"]) == sorted(FIGURES)
    for name in FIGURES:
        _check_png(out / name)
    sheet = _check_png(out / "phases.png")
    # Four snapshots (three entries and the abort) side by side, each showing the robot.
    tiles = np.split(sheet[22:, : sheet.shape[1] // 4 * 4], 4, axis=1)
    for tile in tiles:
        assert (np.abs(tile - tile[0, 0]).sum(axis=2) > 0.1).mean() > 0.01


def test_replay_table_answers_what_happened(
    run_log: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert replay(run_log, tmp_path, False, None) == 0
    text = capsys.readouterr().out
    assert text.startswith(f"run.mcap: FAILED: {SUMMARY_REASON}")
    for needle in (
        "sit",
        "stand",
        "step",
        "abort",
        "timeout 0.7 s",
        "l_knee @ dash",
        "r_knee_y 1.00",
        "real-time factor 2.00",
        "10.0/10.0",
        "operator inputs  1",
        "50.0/50.0",  # the swing foot's QP model, 5 cm from its target while moving
    ):
        assert needle in text, needle


def test_truncated_logs_replay_what_they_hold(
    run_log: Path, summary: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = run_log.read_bytes()
    rng = random.Random(5)
    header_end = 8 + 9 + len(inspect_log(run_log).header.library) + 8  # magic, header record
    cuts = [header_end + 1, 300, len(data) // 3, len(data) - 5]
    cuts += [rng.randrange(header_end, len(data)) for _ in range(4)]
    cut = tmp_path / "cut.mcap"
    full_phases = summary["phases"]
    for n in cuts:
        cut.write_bytes(data[:n])
        got = summarize(cut)
        assert got["log"]["status"] == "recovered", n
        has_summary = "/run/summary" in got["log"]["topics"]  # a cut in the file's index
        assert got["reason"] == (SUMMARY_REASON if has_summary else "incomplete log")
        assert got["success"] is False
        assert got["log"]["messages"] == sum(1 for _ in read_messages(cut))
        phases = got["phases"]
        assert len(phases) <= len(full_phases)
        for p, q in zip(phases[:-1], full_phases, strict=False):
            assert p == q  # every phase that ended before the cut is reported as in the full log
        if phases and phases[-1]["result"] == "open":
            assert phases[-1]["end_s"] == got["log"]["end_s"]
        if len(phases) >= 2:  # the first phase's estimator error is still exact
            est = got["tracking"]["estimate_vs_truth"]["per_phase"][0]
            assert est["rms_norm_m"] == approx(0.002)
        if not has_summary:
            assert got["findings"][-1]["what"].startswith("log ends")
    # The command on a cut in the middle: figures and a repaired copy.
    cut.write_bytes(data[: len(data) // 2])
    fixed = tmp_path / "fixed.mcap"
    assert replay(cut, tmp_path / "cut_out", False, fixed) == 0
    text = capsys.readouterr().out
    assert "FAILED: incomplete log" in text and "log recovered" in text
    assert "log ends during phase 'stand' without a run summary" in text
    for name in ("pelvis.png", "foot_forces.png", "joint_tracking.png", "torque_margin.png"):
        _check_png(tmp_path / "cut_out" / name)
    assert inspect_log(fixed).finished
    repaired = summarize(fixed)
    assert repaired["log"]["status"] == "finished"
    assert repaired["phases"] == summarize(cut)["phases"]


def _foreign_mcap(path: Path) -> None:
    with open(path, "wb") as f:
        writer = Writer(f)
        writer.start(profile="", library="some-other-recorder 2.0")
        schema = writer.register_schema("Odometry", "jsonschema", b'{"type": "object"}')
        for topic in ("/odom", "/camera/points"):
            channel = writer.register_channel(topic, "json", schema)
            for k in range(5):
                writer.add_message(channel, k * 1000, b'{"x": 1.0}', k * 1000)
        writer.finish()


def test_foreign_and_unreadable_files_exit_2_with_one_line(
    run_log: Path, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    png = tmp_path / "picture.png"
    assert replay(run_log, tmp_path / "figs", True, None) == 0
    png.write_bytes((tmp_path / "figs" / "pelvis.png").read_bytes())
    noise = tmp_path / "noise.mcap"
    noise.write_bytes(random.Random(1).randbytes(4096))
    other = tmp_path / "other.mcap"
    _foreign_mcap(other)
    stub = tmp_path / "stub.mcap"
    stub.write_bytes(run_log.read_bytes()[:5])  # ends inside the magic bytes
    capfd.readouterr()
    cases = {
        png: "not an MCAP file",
        noise: "not an MCAP file",
        other: "not a contactplan run log (written by 'some-other-recorder 2.0'; "
        "topics: /camera/points, /odom)",
        stub: "before its header",
        tmp_path / "missing.mcap": "no such file",
        tmp_path: "not a file",
    }
    for path, message in cases.items():
        assert replay(path, tmp_path / "never", False, None) == 2, path
        out, err = capfd.readouterr()
        assert out == "" and err.count("\n") == 1 and "Traceback" not in err, err
        assert err.startswith("error: ") and message in err, err
        with pytest.raises(NotARunLog):
            summarize(path)
    assert not (tmp_path / "never").exists()


# --- the shipped Foxglove layout -----------------------------------------------------------------

LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove-layout.json"


def _panels(node: Any) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


def _field_exists(schema: dict[str, Any], path: str) -> bool:
    """Does a Foxglove message path like `sensors[0].upward_force` name a schema field?"""
    node = schema
    for part in path.split("."):
        name, _, index = part.partition("[")
        node = node.get("properties", {}).get(name)
        if node is None:
            return False
        if index:
            node = node.get("items", {})
    return True


def test_the_foxglove_layout_shows_logged_fields_only() -> None:
    from contactplan.log import TOPICS

    layout = json.loads(LAYOUT.read_text())
    panels = _panels(layout["layout"])
    assert sorted(panels) == sorted(layout["configById"])  # every panel placed, none dangling
    kinds = {p.split("!")[0] for p in panels}
    assert {"3D", "Plot", "RosOut"} <= kinds
    plotted = []
    for config in layout["configById"].values():
        for entry in config.get("paths", []):
            topic = max((t for t in TOPICS if entry["value"].startswith(t + ".")), key=len)
            field = entry["value"][len(topic) + 1 :]
            assert _field_exists(TOPICS[topic].schema, field), entry["value"]
            plotted.append(topic)
        if "topicToRender" in config:
            assert config["topicToRender"] == "/log"
    assert {"/truth/base", "/estimate/base", "/desired/base", "/sensors/foot_ft"} <= set(plotted)
    three_d = layout["configById"]["3D!robot"]
    assert three_d["followTf"] == "world"
    assert any(layer["layerId"] == "foxglove.Urdf" for layer in three_d["layers"].values())
