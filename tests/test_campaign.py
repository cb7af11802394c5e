"""Robustness campaigns: reproducible draws, the report's statistics, the command line, and
the same trials on local processes and on Ray."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from contactplan.campaign.command import _rerun_command
from contactplan.campaign.draw import TrialDrawer, contact_bodies, phase_holds
from contactplan.campaign.report import summarize, text_report, wilson_interval
from contactplan.campaign.runner import run_ray, trial_seeds
from contactplan.campaign.trial import NONDETERMINISTIC, run_trial, signs_before
from contactplan.cli import app, run_planner
from contactplan.spec.campaign import CampaignSpec, SectionError, load_campaign, only_sections
from contactplan.spec.errors import SpecError
from contactplan.spec.project import load_task

ROOT = Path(__file__).resolve().parents[1]
TASK = ROOT / "tests" / "data" / "seated_foot_out.yaml"
SHORT = 1.0  # [s] simulated per trial in the command-line tests (they check the plumbing)


@pytest.fixture(scope="module")
def setup() -> tuple:
    loaded = load_task(TASK)
    plan, _ = run_planner(loaded, None, None, True, False)
    return loaded, plan


def _drawer(setup: tuple, spec: CampaignSpec | None = None) -> TrialDrawer:
    loaded, plan = setup
    return TrialDrawer(spec or CampaignSpec(), loaded, plan)


# -- draws -------------------------------------------------------------------------------


def test_draws_are_reproducible_per_seed_and_differ_between_seeds(setup: tuple) -> None:
    a, b = _drawer(setup).draw(7), _drawer(setup).draw(7)
    assert a.faults.as_dict() == b.faults.as_dict() and a.parameters == b.parameters
    assert a.faults.as_dict() != _drawer(setup).draw(8).faults.as_dict()


def test_switching_a_section_off_leaves_the_other_draws_alone(setup: tuple) -> None:
    full = _drawer(setup).draw(11).faults
    quiet = _drawer(setup, CampaignSpec(placement=None, events={"push": None})).draw(11).faults
    assert quiet.placement == {} and quiet.pushes == []
    assert quiet.inertia == full.inertia and quiet.noise == full.noise
    assert quiet.body_friction == full.body_friction and quiet.patches == full.patches


def test_only_keeps_one_section_with_the_draws_it_had(setup: tuple) -> None:
    loaded, _ = setup
    full = _drawer(setup).draw(11).faults
    alone = _drawer(setup, only_sections(CampaignSpec(), ["placement"])).draw(11).faults
    assert alone.placement == full.placement and alone.placement
    assert alone.inertia == {} and alone.noise is None and alone.body_friction == {}
    assert alone.pushes == [] and alone.patches == [] and alone.contact_losses == []
    # events one by one: the push, nothing else
    spec = load_campaign(None, loaded, ["push"])
    assert spec.model is None and spec.placement is None and spec.events.slip is None
    pushed = _drawer(setup, spec).draw(11).faults
    assert pushed.pushes == full.pushes and pushed.placement == {} and pushed.patches == []


def test_only_refuses_unknown_and_switched_off_sections(setup: tuple) -> None:
    with pytest.raises(SectionError, match="did you mean 'placement'"):
        only_sections(CampaignSpec(), ["placment"])
    with pytest.raises(SectionError, match="'latency' is off"):
        only_sections(CampaignSpec(), ["latency"])  # off by default: nothing to keep
    kept = only_sections(CampaignSpec(latency={"ticks_min": 1, "ticks_max": 2}), ["latency"])
    assert kept.latency is not None and kept.model is None and kept.events.push is None
    for args in (["campaign", str(TASK), "-n", "1", "--only", "placment"],
                 ["campaign", str(TASK), "-n", "1", "--only", "latency"],
                 ["run", str(TASK), "--only", "push"]):
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 2 and "--only" in result.stderr, args


def test_run_seed_only_injects_that_section_alone(tmp_path: Path, setup: tuple) -> None:
    """`run --seed S --only push`: the log's faults are trial S's push and nothing else."""
    from contactplan.analysis.rundata import load_run

    result = CliRunner().invoke(app, ["run", str(TASK), "--seed", "11", "--only", "push",
                                      "--max-time", "0.2", "-o", str(tmp_path), "--json"])
    assert result.exit_code == 1, result.stderr  # stopped after 0.2 s: not finished
    faults = json.loads(load_run(tmp_path / "run.mcap").metadata["faults"]["json"])
    full = _drawer(setup).draw(11).faults.as_dict()
    assert faults["pushes"] == json.loads(json.dumps(full["pushes"])) and faults["pushes"]
    assert faults["placement"] == {} and faults["noise"] is None and faults["inertia"] == {}


def test_the_draws_campaign_injects_only_a_tiny_force_noise(setup: tuple) -> None:
    loaded, _ = setup
    spec = load_campaign(ROOT / "docs" / "examples" / "campaign_draws.yaml", loaded)
    faults = _drawer(setup, spec).draw(3).faults
    assert faults.noise is not None and faults.noise.foot_force_sigma == 0.01
    others = {k: v for k, v in dataclasses.asdict(faults.noise).items()
              if k != "foot_force_sigma"}
    assert all(not np.any(v) for v in others.values()), others
    assert faults.placement == {} and faults.inertia == {} and faults.pushes == []
    assert faults.body_friction == {} and faults.patches == [] and faults.contact_losses == []


def test_the_rerun_command_keeps_the_sections() -> None:
    command = _rerun_command(TASK, None, None, None, ["placement", "push"])
    assert command.endswith("--seed {seed} --only placement --only push")


def test_draws_stay_inside_their_ranges(setup: tuple) -> None:
    loaded, _ = setup
    spec = CampaignSpec(latency={"ticks_min": 1, "ticks_max": 3})
    drawer = _drawer(setup, spec)
    efforts = {j.name: j.effort for j in loaded.urdf.actuated}
    latencies = set()
    for seed in range(40):
        f = drawer.draw(seed).faults
        scales = np.array([e.mass_scale for e in f.inertia.values()])
        offsets = np.array([e.com_offset for e in f.inertia.values()])
        assert np.all(np.abs(scales - 1.0) <= 0.05) and np.all(np.abs(offsets) <= 0.02)
        assert all(0.0 <= f.joint_friction[n] <= 0.01 * efforts[n] for n in efforts)
        assert all(0.5 <= mu <= 1.0 for mu in f.body_friction.values())
        for placement in f.placement.values():
            assert np.all(np.abs(placement.offset) <= 0.02) and abs(placement.yaw) <= 0.03
        assert np.all(np.abs(f.noise.imu_gyro_bias) <= 0.002)
        for push in f.pushes:
            assert 50.0 <= math.hypot(*push.force[:2]) <= 150.0 and push.force[2] == 0.0
        latencies.add(f.latency_ticks)
    assert latencies == {1, 2, 3}


def test_common_mass_error_scales_every_link_alike(setup: tuple) -> None:
    spec = CampaignSpec(model={"mass_error": 0.0, "common_mass_error": 0.2, "com_offset": 0.0})
    totals = []
    for seed in range(20):
        trial = _drawer(setup, spec).draw(seed)
        scales = {e.mass_scale for e in trial.faults.inertia.values()}
        assert len(scales) == 1 and abs(scales.pop() - 1.0) <= 0.2
        totals.append(trial.parameters["mass_total_error"])
    assert max(np.abs(totals)) > 0.1  # really systematic: the total moves by up to 20 %


def test_default_bodies_are_what_the_task_touches(setup: tuple) -> None:
    loaded, _ = setup
    f = _drawer(setup).draw(0).faults
    touched = set(contact_bodies(loaded.task))
    assert set(f.body_friction) == touched
    # the surface under the feet at the start is the reference: never misplaced
    assert set(f.placement) == touched - {"floor_pan"}
    obstacles = {b.name for b in loaded.environment.bodies if b.obstacle}
    assert not obstacles & (set(f.placement) | set(f.body_friction))


def test_slip_patch_lies_where_the_swing_foot_is_planned_to_land(setup: tuple) -> None:
    loaded, plan = setup
    spec = CampaignSpec(events={"slip": {"probability": 1.0}})
    patch = _drawer(setup, spec).draw(3).faults.patches[0]
    candidate = next(c for phase in plan["phases"] for c in phase["candidates"]
                     if c["id"] == plan["sequence"][1])
    corners = set(loaded.robot.feet["r_foot"].corners)
    sole = np.mean([c["target"] for c in candidate["contacts"] if c["frame"] in corners], axis=0)
    platform = next(b for b in loaded.environment.bodies if b.name == "platform")
    assert patch.body == "platform" and 0.2 <= patch.friction <= 0.4
    centre_world = np.add(platform.position[:2], patch.center)  # the platform is not rotated
    half = np.array(patch.size) / 2
    assert np.all(np.abs(sole[:2] - centre_world) <= half)  # the sole centre is on the pad


def test_contact_losses_hit_held_point_contacts(setup: tuple) -> None:
    loaded, _ = setup
    spec = CampaignSpec(events={"contact_loss": {"probability": 1.0}})
    holds = phase_holds(loaded.task)
    point_contacts = {(c.point, c.surface.split(".")[0]) for phase in loaded.task.phases
                      for c in phase.contacts if c.kind == "point"}
    for seed in range(10):
        (loss,) = _drawer(setup, spec).draw(seed).faults.contact_losses
        assert (loss.point, loss.body) in point_contacts
        assert any(a <= loss.time and loss.time + loss.duration <= b + 1e-9 for a, b in holds)


def test_a_trial_that_cannot_run_is_reported_not_raised(setup: tuple) -> None:
    _, plan = setup
    bad = CampaignSpec(friction={"bodies": ["no_such_body"]}).model_dump(mode="json")
    outcome = run_trial(str(TASK), plan, bad, 0)
    assert outcome["ended"] == "exception" and not outcome["success"]
    assert "no_such_body" in outcome["reason"]


# -- campaign file -------------------------------------------------------------------------


def test_campaign_file_errors_name_file_line_and_field(tmp_path: Path, setup: tuple) -> None:
    loaded, _ = setup
    path = tmp_path / "c.yaml"
    path.write_text("placement:\n  bodies: [platform, platfrom]\nevents:\n  push: {forse: 1}\n")
    with pytest.raises(SpecError) as info:
        load_campaign(path, loaded)
    assert "forse" in str(info.value) and ":4:" in str(info.value)
    path.write_text("placement:\n  bodies: [platform, platfrom]\n")
    with pytest.raises(SpecError) as info:
        load_campaign(path, loaded)
    text = str(info.value)
    assert f"{path}:2" in text and "placement.bodies[1]" in text and "'platform'" in text
    result = CliRunner().invoke(app, ["campaign", str(TASK), "-n", "1", "--campaign", str(path)])
    assert result.exit_code == 2 and "platfrom" in result.stderr


def test_a_bad_plan_file_is_bad_input(tmp_path: Path) -> None:
    missing = tmp_path / "none.json"
    result = CliRunner().invoke(app, ["campaign", str(TASK), "-n", "1", "--plan", str(missing)])
    assert result.exit_code == 2 and "none.json" in result.stderr


def test_run_campaign_needs_a_seed(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["run", str(TASK), "--campaign", str(tmp_path / "c.yaml")])
    assert result.exit_code == 2 and "--seed" in result.stderr


def test_interval_reads_as_a_pair() -> None:
    spec = CampaignSpec.model_validate({"friction": {"range": [0.3, 0.9]}})
    assert spec.friction is not None and spec.friction.range.high == 0.9
    with pytest.raises(ValueError, match="low must not exceed high"):
        CampaignSpec.model_validate({"friction": {"range": [0.9, 0.3]}})


# -- statistics ----------------------------------------------------------------------------


def _wilson_closed_form(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


@pytest.mark.parametrize("k,n", [(95, 100), (0, 10), (10, 10), (3, 7), (1, 1)])
def test_wilson_interval_matches_the_closed_form(k: int, n: int) -> None:
    np.testing.assert_allclose(wilson_interval(k, n), _wilson_closed_form(k, n), atol=1e-12)


def test_wilson_interval_known_value() -> None:
    lo, hi = wilson_interval(95, 100)  # textbook: 95/100 -> [0.888, 0.978]
    assert lo == pytest.approx(0.8883, abs=1e-4) and hi == pytest.approx(0.9785, abs=1e-4)


def test_trial_seeds_are_consecutive() -> None:
    assert trial_seeds(5, 3) == [5, 6, 7]
    with pytest.raises(ValueError):
        trial_seeds(0, 0)


def test_summary_counts_and_groups_failures() -> None:
    outcomes = [
        {"seed": 0, "success": True, "phase": None, "reason": "ok", "ended": "completed",
         "estimator_max": 0.03, "estimator_rms": 0.02, "pelvis_tracking_rms": 0.01},
        {"seed": 1, "success": False, "phase": "sit", "reason": "tilt", "ended": "safe_hold",
         "estimator_max": 0.09, "estimator_rms": 0.05, "pelvis_tracking_rms": 0.04},
        {"seed": 2, "success": False, "phase": "sit", "reason": "x", "ended": "exception"},
    ]
    s = summarize(outcomes, {"a": 1})
    assert (s["trials"], s["successes"]) == (3, 1) and s["success_rate"] == pytest.approx(1 / 3)
    assert s["failures"] == [
        {"seed": 1, "phase": "sit", "reason": "tilt", "ended": "safe_hold", "signs": []},
        {"seed": 2, "phase": "sit", "reason": "x", "ended": "exception", "signs": []},
    ]
    assert s["failures_by_phase"] == {"sit": 2}
    assert s["worst"]["estimator_max"] == {"value": 0.09, "seed": 1}
    assert s["worst"]["obstacle_force"] is None  # no trial reported obstacles
    assert s["parameters"] == {"a": 1}


def test_the_summary_names_the_hardest_obstacle_contact() -> None:
    touches = [{"link": "head", "body": "post", "peak_force": 326.0},
               {"link": "utorso", "body": "rail", "peak_force": 927.0}]
    outcomes = [
        {"seed": 4, "success": True, "phase": None, "reason": "ok", "ended": "completed",
         "obstacle_force": 927.0, "obstacle_contacts": touches},
        {"seed": 5, "success": True, "phase": None, "reason": "ok", "ended": "completed",
         "obstacle_force": 0.0, "obstacle_contacts": []},
    ]
    s = summarize(outcomes, {})
    assert s["worst"]["obstacle_force"] == {"value": 927.0, "seed": 4, "contact": "utorso on rail"}
    assert "worst obstacle force       927 N   (seed 4, utorso on rail)" in text_report(s, "{seed}")


def test_a_failed_trial_reports_the_physical_findings_of_its_last_seconds() -> None:
    findings = [
        {"time_s": 8.7, "what": "r_foot slides", "kind": "slide"},  # long before: not a sign
        {"time_s": 50.0, "what": "operator input", "kind": "input"},
        {"time_s": 51.7, "what": "r_foot rolls onto an edge", "kind": "roll"},
        {"time_s": 52.4, "what": "centre of mass leaves", "kind": "balance"},
        {"time_s": 53.0, "what": "phase aborted", "kind": "abort"},
        {"time_s": 53.5, "what": "joint at its limit", "kind": "torque"},  # after the stop
    ]
    assert signs_before(findings, 53.0) == [
        {"time_s": 51.7, "what": "r_foot rolls onto an edge"},
        {"time_s": 52.4, "what": "centre of mass leaves"}]
    unplanned = [  # the replay's unplanned_contacts: only those lasting into the window
        {"link": "head", "body": "post", "obstacle": True, "start_s": 20.0, "end_s": 49.9,
         "peak_force": 300.0},
        {"link": "utorso", "body": "rail", "obstacle": True, "start_s": 12.0, "end_s": 53.0,
         "peak_force": 3294.0},
        {"link": "l_hand", "body": "dash", "obstacle": False, "start_s": 51.9, "end_s": 52.0,
         "peak_force": 80.0},
        {"link": "r_hand", "body": "dash", "obstacle": False, "start_s": 53.2, "end_s": 54.0,
         "peak_force": 80.0}]
    assert signs_before(findings, 53.0, unplanned=unplanned) == [
        {"time_s": 50.0, "what": "utorso presses on rail, an obstacle, since 12.000 s: up to "
                                 "3294 N"},
        {"time_s": 51.7, "what": "r_foot rolls onto an edge"},
        {"time_s": 51.9, "what": "l_hand presses on dash, not a contact of the plan, since "
                                 "51.900 s: up to 80 N"},
        {"time_s": 52.4, "what": "centre of mass leaves"}]
    text = text_report(summarize([{"seed": 2, "success": False, "phase": "move", "reason": "r",
                                   "ended": "safe_hold",
                                   "signs": signs_before(findings, 53.0)}], {}), "{seed}")
    assert "51.70 s  r_foot rolls onto an edge" in text


# -- command line, end to end --------------------------------------------------------------


@pytest.fixture(scope="module")
def short_campaign(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict, int]:
    out = tmp_path_factory.mktemp("campaign")
    result = CliRunner().invoke(app, [
        "campaign", str(TASK), "--trials", "2", "--seed", "4", "-j", "2", "-o", str(out),
        "--max-time", str(SHORT), "--keep-logs", "--json"])
    return out, json.loads(result.stdout), result.exit_code


def test_campaign_json_has_the_documented_shape(short_campaign: tuple[Path, dict, int]) -> None:
    out, summary, code = short_campaign
    assert code == 0  # the default --require 0 accepts any success rate
    assert summary["trials"] == 2 and 0 <= summary["successes"] <= 2
    assert summary["success_rate"] == summary["successes"] / 2
    lo, hi = summary["wilson_95"]
    assert 0.0 <= lo <= summary["success_rate"] <= hi <= 1.0
    assert summary["parameters"] == CampaignSpec().model_dump(mode="json", by_alias=True)
    # stopped after 1 s, nothing finishes: each trial fails with its seed, phase and reason
    assert [f["seed"] for f in summary["failures"]] == [4, 5]
    for failure in summary["failures"]:
        assert failure["phase"] == "sit" and "time budget" in failure["reason"]
        assert failure["ended"] == "safe_hold"  # a safe hold with a reason, no exception
        assert isinstance(failure["signs"], list)  # findings of its last 3 s (maybe none)
    assert "--seed {seed}" in summary["rerun"]
    assert (out / "campaign.json").is_file() and Path(summary["plot"]).is_file()
    for seed in (4, 5):
        assert (out / "trials" / f"seed_{seed}" / "run.mcap").is_file()


def test_a_failed_trial_re_runs_alone_with_the_same_result(
        short_campaign: tuple[Path, dict, int], tmp_path: Path) -> None:
    out, _, _ = short_campaign
    outcomes = {o["seed"]: o for o in json.loads((out / "campaign.json").read_text())["outcomes"]}
    result = CliRunner().invoke(app, ["run", str(TASK), "--seed", "5", "--max-time", str(SHORT),
                                      "-o", str(tmp_path), "--json"])
    assert result.exit_code == 1
    alone = json.loads(result.stdout)
    for key in ("pelvis_tracking_rms", "estimator_rms", "estimator_max", "sim_time_s"):
        assert alone[key] == outcomes[5][key], key


def test_ray_runs_the_same_trials_with_identical_results(setup: tuple) -> None:
    """Ray tasks on a fresh local cluster vs in-process trials, same seeds (Ray is optional;
    ~15-35 s here, mostly cluster and worker start-up)."""
    pytest.importorskip("ray")
    _, plan = setup
    campaign = CampaignSpec().model_dump(mode="json", by_alias=True)
    seeds, max_time = [4, 5], 0.3
    local = [run_trial(str(TASK), plan, campaign, seed, None, max_time) for seed in seeds]
    remote = run_ray("local", str(TASK), plan, campaign, seeds, max_time=max_time)
    for a, b in zip(local, remote, strict=True):
        for key in NONDETERMINISTIC:
            a.pop(key, None)
            b.pop(key, None)
        assert a["ended"] == "safe_hold" and a["parameters"]
        assert a == b
