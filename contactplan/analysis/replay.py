"""`contactplan replay RUN.mcap`: what happened in a run and where it went wrong, from its log.

`replay()` is the whole command behind the CLI's option parsing: summary on stdout (a compact
table, or JSON), figures as PNG files, optionally a repaired copy of an interrupted log. Exit
codes: 0 the log was replayed (whatever the run's outcome), 2 the file cannot be replayed
(missing, not MCAP, another tool's MCAP, output not writable) with a one-line message on stderr.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from contactplan.analysis.plots import write_plots
from contactplan.analysis.rundata import NotARunLog, load_run
from contactplan.analysis.summary import summarize_run

MAX_CONTACT_ROWS = 20
MAX_TORQUE_JOINTS = 5


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def replay(
    path: Path,
    out_dir: Path | None = None,
    as_json: bool = False,
    repair_to: Path | None = None,
) -> int:
    """Summarize `path`, write its figures into `out_dir` (default: the log's folder), and with
    `repair_to` a finished, indexed copy of the log. Returns the exit code."""
    path = Path(path)
    try:
        run = load_run(path)
    except NotARunLog as error:
        return _fail(str(error))
    summary = summarize_run(run)
    out = Path(out_dir) if out_dir is not None else path.parent
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".contactplan-replay-probe"
        probe.touch()
        probe.unlink()
    except OSError as error:
        return _fail(f"{out}: cannot write figures: {error.strerror or error}")
    written, skipped = write_plots(run, summary, out)
    outputs: dict[str, Any] = {"dir": str(out), "figures": written, "skipped": skipped}
    if repair_to is not None:
        from contactplan.log import repair

        try:
            repair(path, repair_to)
        except (OSError, ValueError) as error:
            return _fail(f"{repair_to}: cannot write the repaired log: {error}")
        outputs["repaired"] = str(repair_to)
    summary["outputs"] = outputs
    if as_json:
        print(json.dumps(summary, indent=2))
    else:
        print(format_summary(summary))
    for name, reason in skipped.items():
        if reason.startswith("failed"):
            print(f"warning: {name} {reason}", file=sys.stderr)
    return 0


# --- the human summary -------------------------------------------------------------------------


def _s(value: float | None, digits: int = 3, unit: str = "") -> str:
    return "-" if value is None else f"{value:.{digits}f}{unit}"


def _mm(stats: dict[str, Any] | None) -> str:
    """'rms/max' of an error section entry, in millimetres."""
    if not stats or stats.get("rms_norm_m") is None:
        return "-"
    return f"{stats['rms_norm_m'] * 1e3:.1f}/{stats['max_norm_m'] * 1e3:.1f}"


def _clip(text: str, width: int) -> str:
    return text if len(text) <= width else text[: width - 3] + "..."


def format_summary(summary: dict[str, Any]) -> str:
    """A compact, fixed-width text report of a summary dict."""
    log = summary["log"]
    verdict = "SUCCESS" if summary["success"] else "FAILED"
    lines = [f"{Path(summary['file']).name}: {verdict}: {summary['reason']}"]
    state = "finished" if log["finished"] else f"recovered ({log['problem']})"
    lines.append(
        f"  log {state}, {log['messages']} messages, {log['chunks']} chunks; "
        f"sim {_s(summary['sim_time_s'], 2, ' s')}, wall {_s(summary['wall_time_s'], 2, ' s')}, "
        f"real-time factor {_s(summary['real_time_factor'], 2)}"
    )
    if log["malformed"]:
        bad = ", ".join(f"{t} {n}" for t, n in log["malformed"].items())
        lines.append(f"  malformed messages skipped: {bad}")

    tracking = summary["tracking"]
    desired, estimate = tracking["desired_vs_truth"], tracking["estimate_vs_truth"]
    lines += [
        "",
        f"  {'phase':<22}{'start':>8}{'end':>8}{'dur':>8}  {'result':<11}"
        f"{'track mm':>13}{'est. mm':>13}  reason",
        "  " + "-" * 94,
    ]
    for k, p in enumerate(summary["phases"]):
        lines.append(
            f"  {_clip(p['phase'], 21):<22}{_s(p['start_s']):>8}{_s(p['end_s']):>8}"
            f"{_s(p['duration_s']):>8}  {p['result']:<11}{_mm(desired['per_phase'][k]):>13}"
            f"{_mm(estimate['per_phase'][k]):>13}  {_clip(p['reason'], 40)}"
        )
    if not summary["phases"]:
        lines.append("  (no /phase events)")
    lines.append(
        f"  {'overall (rms/max of |error|)':<59}{_mm(desired['overall']):>13}"
        f"{_mm(estimate['overall']):>13}"
    )

    moving = {name: p["moving"] for name, p in tracking.get("points_model_vs_target", {}).items()
              if p["moving"]["samples"]}
    if moving:
        lines += ["", f"  {'QP model vs target, while moving':<40}{'mm rms/max':>15}"
                      f"{'max at':>8}"]
        for name, stats in moving.items():
            lines.append(f"  {_clip(name, 39):<40}{_mm(stats):>15}"
                         f"{_s(stats['max_time_s']):>8}")

    contacts = summary["contacts"]
    lines += ["", f"  {'contact (link @ body)':<40}{'from':>8}{'to':>8}{'dur':>8}{'peak N':>9}"]
    for c in contacts[:MAX_CONTACT_ROWS]:
        lines.append(
            f"  {_clip(c['link'] + ' @ ' + c['body'], 39):<40}{_s(c['start_s']):>8}"
            f"{_s(c['end_s']):>8}{_s(c['duration_s']):>8}{_s(c['peak_force_n'], 0):>9}"
        )
    if len(contacts) > MAX_CONTACT_ROWS:
        lines.append(f"  ... {len(contacts) - MAX_CONTACT_ROWS} more (see --json)")
    if not contacts:
        lines.append("  (no /contacts/truth contacts)")

    torque = summary["torque"]
    lines.append("")
    if torque["peak_joint"] is not None:
        rated = sorted(
            (
                (e["peak_ratio"], n)
                for n, e in torque["joints"].items()
                if e["peak_ratio"] is not None
            ),
            reverse=True,
        )[:MAX_TORQUE_JOINTS]
        top = ", ".join(f"{n} {r:.2f}" for r, n in rated)
        lines.append(
            f"  torque  peak |effort|/limit {torque['peak_ratio']:.2f} ({top}); "
            f"limits from {torque['limits_source']}"
        )
    else:
        lines.append(f"  torque  no limit ratio: {torque['limits_problem'] or 'no joint efforts'}")
    worst = summary["joint_tracking"]["worst_joint"]
    if worst is not None:
        w = summary["joint_tracking"]["joints"][worst]
        lines.append(
            f"  joint tracking  worst {worst}: rms {w['rms']:.4f}, "
            f"max {w['max_abs']:.4f} at {w['max_time_s']:.3f} s"
        )
    lines.append(f"  operator inputs  {len(summary['operator_inputs'])}")

    if summary["findings"]:
        lines += ["", "  findings"]
        lines += [f"  {f['time_s']:>9.3f} s  {f['what']}" for f in summary["findings"]]
    outputs = summary.get("outputs")
    if outputs:
        names = [Path(p).name for p in outputs["figures"].values()]
        lines += ["", f"  figures in {outputs['dir']}: {', '.join(names) or 'none'}"]
        for name, reason in outputs["skipped"].items():
            lines.append(f"    skipped {name}: {reason}")
        if "repaired" in outputs:
            lines.append(f"  repaired copy: {outputs['repaired']}")
    return "\n".join(lines)
