"""PNG figures of a run log: pelvis tracking, foot forces, joint tracking, torque margin, and a
contact sheet of the robot at each phase boundary.

Figures are drawn on `matplotlib.figure.Figure` objects with the Agg canvas (no pyplot state,
no display). Each figure function raises `NothingToPlot` when the log lacks its data, so a
partial log still gets every figure it can support. Phase boundaries are dotted vertical lines
labelled with the phase entered, as in the paper's Fig. 9.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from contactplan.analysis.rundata import (
    RunData,
    Series,
    environment_spec,
    is_urdf,
    yaml_attachments,
)
from contactplan.analysis.summary import aligned_joint_error, effort_ratio

MAX_POINTS = 4000  # per line: more is invisible at figure resolution and slow to draw
HEATMAP_COLUMNS = 1000
MAX_SNAPSHOTS = 24
REFERENCE_JUMP_M = 0.02  # a reference point moving more than this in one sample: a new anchor
REFERENCE_SAME_M = 0.05  # anchors closer than this share a colour


class NothingToPlot(Exception):
    """The log does not hold what a figure needs (the message says what is missing)."""


# --- helpers -----------------------------------------------------------------------------------


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height), dpi=100)
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path


def _stride(t: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    step = max(1, len(t) // MAX_POINTS)
    return t[::step], v[::step]


def _bin_reduce(
    t: np.ndarray, v: np.ndarray, bins: int, signed_peak: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Reduce rows of `v` (n, k) to at most `bins` rows keeping peaks: the max (or the value of
    largest magnitude when `signed_peak`), so a one-sample spike survives."""
    n = len(t)
    if n <= bins:
        return t, v
    edges = np.linspace(0, n, bins + 1).astype(int)
    out = np.empty((bins, v.shape[1]))
    for b in range(bins):
        chunk = v[edges[b] : edges[b + 1]]
        filled = np.where(np.isfinite(chunk), chunk, 0.0)
        if signed_peak:
            k = np.argmax(np.abs(filled), axis=0)
            out[b] = filled[k, np.arange(v.shape[1])]
        else:
            out[b] = np.where(np.isfinite(chunk), chunk, -np.inf).max(axis=0)
    centers = t[(edges[:-1] + edges[1:] - 1) // 2]
    return centers, out


def phase_lines(axes: list[Axes], phases: list[dict[str, Any]], label: bool = True) -> None:
    """Dotted lines at each phase entry (labelled on the top axes) and at the last phase end."""
    if not phases:
        return
    top = axes[0]
    lo, hi = phases[0]["start_s"], max(phases[-1]["end_s"], phases[0]["start_s"] + 1e-9)
    lo, hi = min(lo, top.get_xlim()[0]), max(hi, top.get_xlim()[1])
    previous, level = None, 0
    for p in phases:
        for ax in axes:
            ax.axvline(p["start_s"], color="0.45", lw=0.8, ls=":")
        if label:
            # Labels of phases that start close together are stacked, not overprinted.
            close = previous is not None and p["start_s"] - previous < 0.04 * (hi - lo)
            level = level + 1 if close else 0
            previous = p["start_s"]
            top.text(
                p["start_s"],
                1.02 + 0.09 * level,
                p["phase"],
                transform=top.get_xaxis_transform(),
                rotation=30,
                ha="left",
                va="bottom",
                fontsize=7,
                color="0.25",
            )
    last = phases[-1]
    colour = "tab:red" if last["result"] == "abort" else "0.45"
    for ax in axes:
        ax.axvline(last["end_s"], color=colour, lw=0.8, ls=":")
    for p in phases:
        if p["result"] == "abort" and p is not last:
            for ax in axes:
                ax.axvline(p["end_s"], color="tab:red", lw=0.8, ls=":")


# --- (1) pelvis: desired, estimated, ground truth ----------------------------------------------


def plot_pelvis(run: RunData, summary: dict[str, Any], path: Path) -> Path:
    lines: list[tuple[str, Series, dict[str, Any]]] = [
        ("ground truth", run.truth_position, {"color": "black", "lw": 1.0}),
        ("estimated", run.estimate_position, {"color": "tab:blue", "lw": 1.0}),
        ("desired", run.desired_position, {"color": "tab:orange", "lw": 1.2, "ls": "--"}),
    ]
    if not any(len(s) for _, s, _ in lines):
        raise NothingToPlot("no /truth/base, /estimate/base or /desired/base messages")
    fig = _figure(9.0, 7.0)
    axes = list(fig.subplots(3, 1, sharex=True))
    for name, series, style in lines:
        if not len(series):
            continue
        t, v = _stride(series.t, series.v)
        for i, ax in enumerate(axes):
            ax.plot(t, v[:, i], label=name, **style)
    for ax, axis in zip(axes, "xyz", strict=True):
        ax.set_ylabel(f"pelvis {axis} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("simulated time [s]")
    phase_lines(axes, summary["phases"])
    fig.suptitle("Pelvis position: desired (dashed), estimated, ground truth", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


# --- (2) foot forces and the estimator's reference point ---------------------------------------


def reference_segments(
    ref: Series, jump_m: float = REFERENCE_JUMP_M
) -> list[tuple[float, float, np.ndarray]]:
    """(start, end, mean point) of each stretch where the reference point stays put."""
    finite = np.isfinite(ref.v).all(axis=1)
    t, v = ref.t[finite], ref.v[finite]
    if len(t) == 0:
        return []
    cuts = np.flatnonzero(np.linalg.norm(np.diff(v, axis=0), axis=1) > jump_m) + 1
    bounds = [0, *cuts.tolist(), len(t)]
    segments = []
    for a, b in zip(bounds, bounds[1:], strict=False):
        end = t[b] if b < len(t) else t[-1]
        segments.append((float(t[a]), float(end), v[a:b].mean(axis=0)))
    return segments


def _anchor_name(run: RunData, t: float, point: np.ndarray) -> str:
    """The contacting link nearest to `point` at time t (needs contact positions), else xyz."""
    if run.contacts:
        times = np.array([s[0] for s in run.contacts])
        k = int(np.clip(np.searchsorted(times, t), 0, len(times) - 1))
        best, best_d = None, 0.15
        for touch in run.contacts[k][1]:
            if touch.position is not None:
                d = float(np.linalg.norm(np.asarray(touch.position) - point))
                if d < best_d:
                    best, best_d = touch.link, d
        if best is not None:
            return best
    return "({:.2f}, {:.2f}, {:.2f})".format(*point)


def plot_foot_forces(run: RunData, summary: dict[str, Any], path: Path) -> Path:
    if not run.foot_forces:
        raise NothingToPlot("no /sensors/foot_ft messages")
    fig = _figure(9.0, 5.0)
    grid = fig.add_gridspec(2, 1, height_ratios=[6, 1], hspace=0.08)
    ax = fig.add_subplot(grid[0])
    band = fig.add_subplot(grid[1], sharex=ax)
    for name, series in sorted(run.foot_forces.items()):
        t, v = _stride(series.t, series.v)
        ax.plot(t, v[:, 0], lw=1.0, label=name)
    ax.set_ylabel("vertical (sole normal) force [N]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    ax.tick_params(labelbottom=False)
    anchors: list[tuple[np.ndarray, str]] = []
    for start, end, point in reference_segments(run.reference_point):
        index = next(
            (i for i, (p, _) in enumerate(anchors) if np.linalg.norm(p - point) < REFERENCE_SAME_M),
            None,
        )
        label = None
        if index is None:
            index = len(anchors)
            anchors.append((point, _anchor_name(run, (start + end) / 2, point)))
            label = anchors[index][1]  # one legend entry per anchor
        band.axvspan(start, end, color=f"C{index % 10}", alpha=0.8, label=label)
    band.set_yticks([])
    band.set_ylabel("ref.", rotation=0, ha="right", va="center", fontsize=8)
    if anchors:
        band.legend(
            loc="upper center",
            bbox_to_anchor=(0.5, -1.6),
            ncol=min(len(anchors), 6),
            fontsize=7,
            frameon=False,
            title="estimator reference point",
            title_fontsize=7,
        )
    else:
        band.text(
            0.5,
            0.5,
            "no /estimate/base reference point",
            transform=band.transAxes,
            ha="center",
            va="center",
            fontsize=7,
        )
    band.set_xlabel("simulated time [s]")
    phase_lines([ax, band], summary["phases"])
    fig.suptitle("Foot forces and the state estimator's reference point", fontsize=10)
    fig.subplots_adjust(left=0.1, right=0.97, top=0.86, bottom=0.26)
    return _save(fig, path)


# --- (3) joint tracking heat map ---------------------------------------------------------------


def plot_joint_tracking(run: RunData, summary: dict[str, Any], path: Path) -> Path:
    commands, states = run.joint_commands, run.joint_states
    if commands is None or states is None or not len(commands.t) or not len(states.t):
        raise NothingToPlot("needs both /joint_commands and /joint_states")
    t, error = aligned_joint_error(commands, states)
    if not len(t):
        raise NothingToPlot("/joint_commands and /joint_states do not overlap in time")
    tb, eb = _bin_reduce(t, error, HEATMAP_COLUMNS, signed_peak=True)
    finite = np.abs(error[np.isfinite(error)])
    scale = float(np.percentile(finite, 99.5)) if len(finite) else 1.0
    scale = scale if scale > 0 else 1e-6
    n = len(commands.names)
    fig = _figure(10.0, max(3.5, 1.6 + 0.16 * n))
    ax = fig.add_subplot()
    step = (tb[-1] - tb[0]) / max(len(tb) - 1, 1)
    image = ax.imshow(
        eb.T,
        aspect="auto",
        cmap="RdBu_r",
        vmin=-scale,
        vmax=scale,
        interpolation="nearest",
        extent=(tb[0] - step / 2, tb[-1] + step / 2, n - 0.5, -0.5),
    )
    ax.set_yticks(range(n))
    ax.set_yticklabels(commands.names, fontsize=max(4, min(8, 260 // max(n, 1))))
    ax.set_xlabel("simulated time [s]")
    fig.colorbar(image, ax=ax, pad=0.01, label="commanded - measured position [rad or m]")
    phase_lines([ax], summary["phases"])
    fig.suptitle(
        "Joint tracking error (colour clipped at the 99.5th percentile of |error|)", fontsize=10
    )
    fig.tight_layout()
    return _save(fig, path)


# --- (4) torque-limit margin -------------------------------------------------------------------


def plot_torque_margin(run: RunData, summary: dict[str, Any], path: Path) -> Path:
    torque = summary["torque"]
    joints = run.joint_states
    if joints is None or not len(joints.t):
        raise NothingToPlot("no /joint_states messages")
    if torque["limits_source"] is None:
        raise NothingToPlot(f"no effort limits: {torque['limits_problem']}")
    limits = {n: e["limit"] for n, e in torque["joints"].items() if e["limit"]}
    ratio = effort_ratio(joints, limits)
    rated = np.isfinite(ratio).any(axis=0)
    per_tick = np.where(np.isfinite(ratio[:, rated]), ratio[:, rated], -np.inf).max(axis=1)
    per_tick[~np.isfinite(per_tick)] = np.nan
    tb, vb = _bin_reduce(joints.t, per_tick[:, None], MAX_POINTS, signed_peak=False)
    names = [n for n, ok in zip(joints.names, rated, strict=True) if ok]
    peaks = np.array([torque["joints"][n]["peak_ratio"] for n in names], dtype=float)
    fig = _figure(10.0, 7.5)
    grid = fig.add_gridspec(2, 1, height_ratios=[1, 1.3], hspace=0.45)
    ax = fig.add_subplot(grid[0])
    ax.plot(tb, vb[:, 0], color="tab:purple", lw=1.0)
    ax.axhline(1.0, color="tab:red", ls="--", lw=1.0, label="limit")
    ax.set_ylim(0, max(1.1, float(np.nanmax(vb)) * 1.05 if np.isfinite(vb).any() else 1.1))
    ax.set_ylabel("max |effort| / limit")
    ax.set_xlabel("simulated time [s]")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8)
    phase_lines([ax], summary["phases"])
    bars = fig.add_subplot(grid[1])
    colours = [
        "tab:red" if p >= 1.0 - 1e-9 else "tab:orange" if p >= 0.8 else "tab:green" for p in peaks
    ]
    bars.bar(range(len(names)), peaks, color=colours)
    bars.axhline(1.0, color="tab:red", ls="--", lw=1.0)
    bars.set_xticks(range(len(names)))
    bars.set_xticklabels(names, rotation=90, fontsize=max(4, min(8, 300 // max(len(names), 1))))
    bars.set_ylabel("peak |effort| / limit")
    bars.set_xlim(-0.6, len(names) - 0.4)
    fig.suptitle(f"Torque-limit margin (limits from {torque['limits_source']})", fontsize=10)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.88, bottom=0.2)
    return _save(fig, path)


# --- (5) snapshots at phase boundaries ---------------------------------------------------------


@contextmanager
def _native_stdout_to_stderr() -> Iterator[None]:
    """PyBullet's C code prints to file descriptor 1: keep it off stdout (JSON lives there)."""
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):
        yield
        return
    try:
        os.dup2(2, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


@contextmanager
def _quiet_import() -> Iterator[None]:
    """Silence file descriptors 1 and 2 while PyBullet is first imported (a banner, no news)."""
    if "pybullet" in sys.modules:
        yield
        return
    try:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = os.dup(1), os.dup(2)
    except (OSError, ValueError):
        yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def _nearest(t: np.ndarray, at: float) -> int:
    k = int(np.searchsorted(t, at))
    if k >= len(t):
        return len(t) - 1
    if k > 0 and at - t[k - 1] < t[k] - at:
        return k - 1
    return k


def configuration_at(run: RunData, t: float, joint_order: list[str]) -> np.ndarray:
    """Pinocchio q [x, y, z, qx, qy, qz, qw, joints in `joint_order`] from truth and joints;
    joints missing from /joint_states are 0."""
    i = _nearest(run.truth_position.t, t)
    base = np.concatenate([run.truth_position.v[i], run.truth_orientation.v[i]])
    values: dict[str, float] = {}
    js = run.joint_states
    if js is not None and len(js.t):
        k = _nearest(js.t, t)
        values = dict(zip(js.names, js.position[k].tolist(), strict=True))
    return np.concatenate([base, [values.get(name, 0.0) for name in joint_order]])


def _labelled(image: np.ndarray, text: str) -> np.ndarray:
    """The image with a caption strip on top (matplotlib text, so no extra dependency)."""
    h, w, _ = image.shape
    strip = 22
    fig = Figure(figsize=(w / 100, (h + strip) / 100), dpi=100)
    canvas = FigureCanvasAgg(fig)
    fig.figimage(image, xo=0, yo=0, origin="upper")
    fig.text(0.5, 1 - strip / 2 / (h + strip), text, ha="center", va="center", fontsize=8)
    canvas.draw()
    out = np.asarray(canvas.buffer_rgba())[:, :, :3].copy()
    return out[: h + strip, :w]


def _view(files: list[tuple[str, Any]]) -> Any:
    """The attached task's `view` (camera), or None for the default view."""
    from pydantic import ValidationError

    from contactplan.spec.task import ViewSpec

    for _, data in files:
        if isinstance(data, dict) and "phases" in data and isinstance(data.get("view"), dict):
            try:
                return ViewSpec.model_validate(data["view"])
            except ValidationError:
                continue
    return None


def snapshot_times(run: RunData, phases: list[dict[str, Any]]) -> list[tuple[float, str]]:
    """(time, caption) at each phase entry and at the end of the last phase."""
    if not phases:
        if run.start_s is None or run.end_s is None:
            return []
        return [(run.start_s, "log start"), (run.end_s, "log end")]
    times = [(p["start_s"], f"{p['start_s']:.2f} s  enter {p['phase']}") for p in phases]
    last = phases[-1]
    how = {"open": "log ends in", "interrupted": "interrupted"}.get(last["result"], last["result"])
    times.append((last["end_s"], f"{last['end_s']:.2f} s  {how} {last['phase']}"))
    if len(times) > MAX_SNAPSHOTS:  # keep the first ones and the end
        times = times[: MAX_SNAPSHOTS - 1] + times[-1:]
    return times


def phase_snapshots(
    run: RunData, summary: dict[str, Any], path: Path, width: int = 320, height: int = 240
) -> Path:
    """`phases.png`: the robot (ground-truth state) at every phase boundary (the paper's
    Fig. 8), followed by the plan's chosen pose of every phase (Figs. 6-7)."""
    if not run.has_tf:
        raise NothingToPlot("no /tf messages")
    urdf = run.attachment(is_urdf)
    if urdf is None:
        raise NothingToPlot("no URDF attachment")
    if not len(run.truth_position):
        raise NothingToPlot("no /truth/base messages")
    times = snapshot_times(run, summary["phases"])
    if not times:
        raise NothingToPlot("no messages")
    with _quiet_import():  # PyBullet announces its build time on import
        from contactplan.analysis.snapshots import camera_for, contact_sheet, save_png
        from contactplan.emulator.render import render_configuration
        from contactplan.emulator.world import joint_order

    files = yaml_attachments(run)
    environment, view = environment_spec(files), _view(files)
    images = []
    with tempfile.TemporaryDirectory(prefix="contactplan-replay-") as tmp:
        urdf_path = Path(tmp) / Path(urdf.name).name
        if urdf_path.suffix.lower() != ".urdf":
            urdf_path = urdf_path.with_suffix(".urdf")
        urdf_path.write_bytes(urdf.data)
        order = joint_order(urdf_path)
        with _native_stdout_to_stderr():
            for t, caption in times:
                q = configuration_at(run, t, order)
                if np.isfinite(q).all() and np.linalg.norm(q[3:7]) > 1e-9:
                    image = render_configuration(
                        urdf_path, environment, q, camera_for(q, view), width, height
                    )
                else:
                    image = np.full((height, width, 3), 200, dtype=np.uint8)
                    caption += " (non-finite state)"
                images.append(_labelled(image, caption))
            images.extend(_planned_poses(run, urdf_path, environment, view, order, width,
                                         height, render_configuration, camera_for))
    save_png(contact_sheet(images, columns=min(4, len(images))), path)
    return path


def _planned_poses(run: RunData, urdf_path: Path, environment: Any, view: Any,
                   order: list[str], width: int, height: int, render: Callable[..., Any],
                   camera: Callable[..., Any]) -> list[np.ndarray]:
    """The plan's chosen pose of every phase (the paper's Figs. 6-7), if the plan is attached."""
    attachment = run.attachment(lambda a: Path(a.name).name == "plan.json")
    if attachment is None:
        return []
    try:
        plan = json.loads(attachment.data)
        by_id = {c["id"]: c for phase in plan["phases"] for c in phase["candidates"]}
        names = plan["joint_names"]
    except (ValueError, KeyError, TypeError):
        return []
    images = []
    for node in plan.get("sequence", []):
        record = by_id.get(node)
        if record is None:
            continue
        q = np.asarray(record["q"], dtype=float)
        # plan q is in the plan's joint order; the renderer wants the URDF model order
        joints = dict(zip(names, q[7:], strict=False))
        q = np.concatenate([q[:7], [joints.get(n, 0.0) for n in order]])
        image = render(urdf_path, environment, q, camera(q, view), width, height)
        images.append(_labelled(image, f"plan: {node}"))
    return images


# --- all of them -------------------------------------------------------------------------------

FIGURES: dict[str, Callable[[RunData, dict[str, Any], Path], Path]] = {
    "pelvis.png": plot_pelvis,
    "foot_forces.png": plot_foot_forces,
    "joint_tracking.png": plot_joint_tracking,
    "torque_margin.png": plot_torque_margin,
    "phases.png": phase_snapshots,
}


def write_plots(
    run: RunData, summary: dict[str, Any], out_dir: Path
) -> tuple[dict[str, str], dict[str, str]]:
    """Write every figure the log supports: ({name: path}, {name: why it was skipped})."""
    written: dict[str, str] = {}
    skipped: dict[str, str] = {}
    for name, figure in FIGURES.items():
        try:
            written[name] = str(figure(run, summary, out_dir / name))
        except NothingToPlot as reason:
            skipped[name] = str(reason)
        except Exception as error:  # a figure must not cost the user the summary
            if os.environ.get("CONTACTPLAN_DEBUG"):
                raise
            skipped[name] = f"failed: {type(error).__name__}: {error}"
    return written, skipped
