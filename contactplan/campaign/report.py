"""A campaign's report: success rate with its 95 % Wilson interval, failures by phase, the
worst tracking and estimator errors, and the outcome against each randomized parameter."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import binomtest


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (scipy's)."""
    ci = binomtest(successes, trials).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)


def _worst(outcomes: list[dict[str, Any]], key: str) -> dict[str, Any] | None:
    rows = [o for o in outcomes if o.get(key) is not None]
    if not rows:
        return None
    row = max(rows, key=lambda o: o[key])
    worst: dict[str, Any] = {"value": row[key], "seed": row["seed"]}
    if key == "obstacle_force" and row.get("obstacle_contacts"):
        hardest = max(row["obstacle_contacts"], key=lambda c: c["peak_force"])
        worst["contact"] = f"{hardest['link']} on {hardest['body']}"
    return worst


def summarize(outcomes: list[dict[str, Any]], parameters: dict[str, Any]) -> dict[str, Any]:
    """The machine-readable campaign summary (the `--json` output)."""
    n = len(outcomes)
    k = sum(1 for o in outcomes if o["success"])
    failures = [
        {"seed": o["seed"], "phase": o["phase"], "reason": o["reason"], "ended": o["ended"],
         "signs": o.get("signs", [])}
        for o in outcomes
        if not o["success"]
    ]
    return {
        "trials": n,
        "successes": k,
        "success_rate": k / n if n else 0.0,
        "wilson_95": list(wilson_interval(k, n)) if n else [0.0, 1.0],
        "failures": failures,
        "parameters": parameters,
        "failures_by_phase": dict(Counter(str(f["phase"]) for f in failures)),
        "failures_by_end": dict(Counter(f["ended"] for f in failures)),
        "worst": {
            key: _worst(outcomes, key)
            for key in ("pelvis_tracking_rms", "estimator_rms", "estimator_max", "obstacle_force")
        },
    }


def text_report(summary: dict[str, Any], rerun: str) -> str:
    """The report for people; `rerun` is the command with '{seed}' for a failed trial."""
    lo, hi = summary["wilson_95"]
    lines = [
        f"success {summary['successes']}/{summary['trials']} = "
        f"{summary['success_rate'] * 100:.1f} %  (95 % Wilson interval "
        f"{lo * 100:.1f} - {hi * 100:.1f} %)"
    ]
    for key, label in (
        ("pelvis_tracking_rms", "pelvis tracking RMS"),
        ("estimator_rms", "estimator error RMS"),
        ("estimator_max", "estimator error max"),
    ):
        worst = summary["worst"][key]
        if worst is not None:
            lines.append(
                f"  worst {label:<20} {worst['value'] * 100:6.1f} cm  (seed {worst['seed']})"
            )
    worst = summary["worst"].get("obstacle_force")
    if worst is not None and worst["value"] > 0.0:
        lines.append(f"  worst obstacle force    {worst['value']:6.0f} N   (seed {worst['seed']}, "
                     f"{worst['contact']})")
    if summary["failures"]:
        lines.append(
            "failures by phase: "
            + ", ".join(f"{phase} {count}" for phase, count in summary["failures_by_phase"].items())
        )
        lines.append(
            "failures by ending: "
            + ", ".join(f"{end} {count}" for end, count in summary["failures_by_end"].items())
        )
        for f in summary["failures"]:
            lines.append(f"  seed {f['seed']:>5}  {f['phase']}: {f['reason']}  [{f['ended']}]")
            lines += [f"{'':14}{sign['time_s']:.2f} s  {sign['what']}"
                      for sign in f.get("signs", [])]
        lines.append("re-run one alone: " + rerun.format(seed=summary["failures"][0]["seed"]))
    return "\n".join(lines)


def plot_outcomes(outcomes: list[dict[str, Any]], path: Path) -> Path | None:
    """Outcome (success 1 / failure 0, jittered) against every randomized parameter, with
    the success rate per quintile of the parameter; None when nothing varied."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = sorted({k for o in outcomes for k in o.get("parameters", {})})
    series = []
    for name in names:
        x = np.array([_value(o, name) for o in outcomes])
        y = np.array([1.0 if o["success"] else 0.0 for o in outcomes])
        keep = np.isfinite(x)
        if keep.sum() >= 1 and np.ptp(x[keep]) > 0.0:
            series.append((name, x[keep], y[keep]))
    if not series:
        return None
    cols = min(4, len(series))
    rows = math.ceil(len(series) / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 2.4 * rows), squeeze=False)
    jitter = np.random.default_rng(0).uniform(-0.06, 0.06, len(outcomes))
    for ax, (name, x, y) in zip(axes.flat, series, strict=False):
        ax.scatter(x, y + jitter[: len(y)], s=10, c=np.where(y > 0.5, "tab:green", "tab:red"))
        edges = np.quantile(x, np.linspace(0.0, 1.0, 6))
        centres, rates = [], []
        for a, b in zip(edges[:-1], edges[1:], strict=True):
            inside = (x >= a) & (x <= b)
            if inside.any():
                centres.append(0.5 * (a + b))
                rates.append(float(y[inside].mean()))
        ax.plot(centres, rates, "k-", lw=1)
        ax.set_title(name, fontsize=8)
        ax.set_ylim(-0.15, 1.15)
        ax.set_yticks([0, 1], ["fail", "ok"])
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(series) :]:
        ax.axis("off")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _value(outcome: dict[str, Any], name: str) -> float:
    value = outcome.get("parameters", {}).get(name)
    return float("nan") if value is None else float(value)
