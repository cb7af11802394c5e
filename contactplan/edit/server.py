"""The editor's web page: a viser server on the loopback interface around an `EditSession`.

The page shows the robot and the environment, one transform handle per editable frame, the
live checks of the pose, and buttons to snap the contacts, run the phase's pose optimization,
undo it, reset to the file and save. Callbacks run in viser's thread pool; a lock keeps one
edit at a time, and each drag uses the handle's latest pose, so a burst of drag messages
collapses into the last one.
"""

from __future__ import annotations

import contextlib
import io
import threading
from collections.abc import Callable

import numpy as np
import viser

from contactplan.edit.metrics import PoseReport
from contactplan.edit.scene import (
    ContactMarkers,
    RobotView,
    configure_lighting,
    draw_environment,
    view_camera,
)
from contactplan.edit.session import EditSession
from contactplan.spec.errors import SpecError

HANDLE_SCALE = 0.18  # m: length of a handle's arrows
LOOPBACK = "127.0.0.1"


def report_markdown(report: PoseReport, contact_tolerance: float) -> str:
    """The page's live checks of a pose, as markdown."""
    lines = ["**Contacts** (error, accepted up to "
             f"{contact_tolerance * 1e3:.1f} mm)", "", "| contact | surface | error |",
             "|---|---|---|"]
    for c in report.contacts:
        mark = "ok" if c.error <= contact_tolerance else "**off**"
        lines.append(f"| {c.name} | {c.surface} | {c.error * 1e3:.1f} mm {mark} |")
    lines.append("")
    if report.balanced:
        lines.append(f"**Static equilibrium**: balanced; torque ratio "
                     f"{report.torque_ratio:.2f} ({report.worst_joint}), margin "
                     f"{report.torque_margin * 100:.0f} %")
    else:
        lines.append(f"**Static equilibrium**: NOT balanced: {report.residual:.0f} N, N m of "
                     "base wrench no contact force within the friction boxes supplies")
    lines.append("")
    nearest = ", ".join(f"{name} {np.degrees(m):.1f}°" for name, m in report.joint_margins[:4])
    lines.append(f"**Joint-limit margins** (nearest): {nearest}")
    return "\n".join(lines)


def optimization_markdown(record: dict) -> str:
    verdict = "feasible" if record["feasible"] else "infeasible: " + "; ".join(
        record["violations"])
    return (f"**Pose optimization**: {verdict}. Pose cost {record['pose_cost']:.4g}, "
            f"torque ratio {record['torque_ratio']:.2f}, contact error "
            f"{record['contact_error'] * 1e3:.2f} mm, {record['iterations']} iterations in "
            f"{record['solve_time']:.2f} s.")


class EditorApp:
    """The viser server of one editing session."""

    def __init__(self, session: EditSession, port: int = 8080, host: str = LOOPBACK,
                 on_save: Callable[[str], None] | None = None) -> None:
        self.session = session
        self.lock = threading.Lock()
        self.on_save = on_save
        with contextlib.redirect_stdout(io.StringIO()):  # viser's banner: the CLI says the URL
            self.server = viser.ViserServer(host=host, port=port, label="contactplan edit",
                                            verbose=False)
        self.saves = 0
        task = session.loaded.task
        session.robot.update(session.q)
        pelvis = session.robot.position(session.handles["pelvis"])
        camera = self.server.initial_camera
        camera.position = tuple(view_camera(task.view, pelvis))
        camera.look_at = tuple(pelvis)
        camera.up = (0.0, 0.0, 1.0)
        camera.fov = np.radians(50.0)
        configure_lighting(self.server)
        draw_environment(self.server, session.env)
        self.robot_view = RobotView(self.server, session.robot)
        self.markers = ContactMarkers(self.server, session.contacts)
        self.handles: dict[str, viser.TransformControlsHandle] = {}
        for name in session.handles:
            position, wxyz = session.handle_pose(name)
            handle = self.server.scene.add_transform_controls(
                f"/handles/{name}", scale=HANDLE_SCALE, depth_test=False, position=position,
                wxyz=wxyz, disable_sliders=True)
            handle.on_update(self._dragged(name))
            self.handles[name] = handle
        self._gui()
        self._show(session.report())

    # --- page ------------------------------------------------------------------------------

    def _gui(self) -> None:
        s = self.session
        gui = self.server.gui
        gui.add_markdown(f"**{s.loaded.task.name}**: phase `{s.phase.name}`, nominal pose "
                         f"{s.nominal_index}  \n{s.loaded.task_path.name}")
        with gui.add_folder("Pose"):
            gui.add_button("Snap contacts", hint="pull the contacts onto their targets"
                           ).on_click(lambda _: self._act(s.snap))
            gui.add_button("Optimize pose", hint="the phase's pose optimization from here"
                           ).on_click(lambda _: self._optimize())
            gui.add_button("Back to edited pose", hint="undo the optimization"
                           ).on_click(lambda _: self._act(s.back_to_edited))
            gui.add_button("Reset to file", hint="the nominal pose the file gives"
                           ).on_click(lambda _: self._act(s.reset))
            gui.add_button("Save", color="green", hint="write this pose into the task file"
                           ).on_click(lambda _: self._save())
        self.report_text = gui.add_markdown("")
        self.status_text = gui.add_markdown("")

    def _show(self, report: PoseReport, skip: str | None = None) -> None:
        """Draw the session's pose, move the handles (but the one being dragged), checks."""
        s = self.session
        tolerance = s.loaded.task.planner.contact_tolerance
        self.robot_view.update(s.q)
        self.markers.update([c.error for c in report.contacts], tolerance)
        for name, handle in self.handles.items():
            if name != skip:
                handle.position, handle.wxyz = s.handle_pose(name)
        self.report_text.content = report_markdown(report, tolerance)

    def _dragged(self, name: str) -> Callable[[viser.TransformControlsEvent], None]:
        def callback(event: viser.TransformControlsEvent) -> None:
            with self.lock:
                handle = self.handles[name]
                report = self.session.drag(name, np.asarray(handle.position),
                                           np.asarray(handle.wxyz))
                ending = event.phase == "end"
                self._show(report, skip=None if ending else name)

        return callback

    def _act(self, action: Callable[[], PoseReport]) -> None:
        with self.lock:
            self._show(action())
            self.status_text.content = ""

    def _optimize(self) -> None:
        with self.lock:
            self.status_text.content = "*optimizing...*"
            record = self.session.optimize()
            self._show(self.session.report())
            self.status_text.content = optimization_markdown(record)

    def _save(self) -> None:
        with self.lock:
            try:
                result = self.session.save()
            except (SpecError, ValueError) as exc:
                self.status_text.content = f"**Not saved**: {exc}"
                return
            self.saves += 1
            message = (f"Saved nominal pose {self.session.nominal_index} of phase "
                       f"`{self.session.phase.name}` to {result.path.name} "
                       f"({len(result.joints_written)} joints).")
            self.status_text.content = message
            if self.on_save is not None:
                self.on_save(message)

    # --- server ----------------------------------------------------------------------------

    @property
    def url(self) -> str:
        return f"http://{self.server.get_host()}:{self.server.get_port()}"

    def stop(self) -> None:
        with contextlib.redirect_stdout(io.StringIO()):
            self.server.stop()
