"""The pose editor in a real browser: headless Chromium drags a handle, optimizes, saves.

The drag is a real mouse gesture on the transform handle's arrow: the camera pose and canvas
size the page reports to the server project the arrow to pixels. The screenshot is kept in
test-artifacts/editor/ (or $CONTACTPLAN_TEST_ARTIFACTS/editor/) for people to look at.
"""

from __future__ import annotations

import os
import shutil
import socket
import time
from pathlib import Path

import numpy as np
import pytest
from editor_files import task_copy

from contactplan.edit.server import HANDLE_SCALE, EditorApp
from contactplan.edit.session import EditSession
from contactplan.spec.project import load_task

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="needs Debian's chromium (apt-get install chromium)")

REPO = Path(__file__).resolve().parents[1]
ARTIFACTS = Path(os.environ.get("CONTACTPLAN_TEST_ARTIFACTS", REPO / "test-artifacts")) / "editor"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait(condition, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def _camera_ready(app: EditorApp):
    clients = list(app.server.get_clients().values())
    if not clients:
        return None
    try:
        clients[0].camera.image_width  # noqa: B018 - raises until the page reported its camera
    except AssertionError:
        return None
    return clients[0].camera


def _project(camera, point: np.ndarray) -> tuple[float, float]:
    """Pixel of a world point: viser reports OpenCV-convention cameras (z forward, y down)."""
    import viser.transforms as tf

    rotation = tf.SO3(np.asarray(camera.wxyz)).as_matrix()
    p = rotation.T @ (np.asarray(point) - np.asarray(camera.position))
    assert p[2] > 0, "point behind the camera"
    focal = 0.5 * camera.image_height / np.tan(0.5 * camera.fov)
    return (0.5 * camera.image_width + focal * p[0] / p[2],
            0.5 * camera.image_height + focal * p[1] / p[2])


def _rendered(page) -> None:
    """Wait until the page has drawn frames with the whole scene: the first full frames
    compile every shader, which software WebGL takes seconds for."""
    for _ in range(3):
        page.evaluate("() => new Promise(done => requestAnimationFrame("
                      "() => requestAnimationFrame(done)))")


def _drag_arrow(page, camera, position, rotation, distance: float) -> np.ndarray:
    """Drag the handle's arrow that looks longest on screen by `distance` metres; returns
    the world direction of that arrow."""
    best = None
    for k in range(3):
        axis = rotation[:, k]
        start = position + 0.6 * HANDLE_SCALE * axis
        a, b = _project(camera, start), _project(camera, start + distance * axis)
        length = float(np.hypot(b[0] - a[0], b[1] - a[1]))
        if best is None or length > best[0]:
            best = (length, a, b, axis)
    assert best is not None and best[0] > 30, "no handle arrow is visible enough to drag"
    _, a, b, axis = best
    page.mouse.move(*a)
    page.mouse.down()
    for i in range(1, 9):
        page.mouse.move(a[0] + (b[0] - a[0]) * i / 8, a[1] + (b[1] - a[1]) * i / 8)
    page.mouse.up()
    return axis


def test_browser_drag_optimize_save(tmp_path):
    from playwright.sync_api import sync_playwright

    path = task_copy(tmp_path, "squat_task.yaml")
    original = path.read_text()
    session = EditSession(load_task(path), "stand")
    app = EditorApp(session, port=_free_port())
    assert app.url.startswith("http://127.0.0.1:")
    handle = "r_hand"
    frame = session.handles[handle]
    session.robot.update(session.q)
    start = session.robot.position(frame)
    start_rotation = session.robot.rotation(frame)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    try:
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            try:
                page = browser.new_page(viewport={"width": 1024, "height": 700})
                page.goto(app.url)
                camera = _wait(lambda: _camera_ready(app), 20, "the page to connect")
                page.get_by_text("Static equilibrium").wait_for(timeout=20_000)
                _rendered(page)
                moved = 0.0
                for _ in range(3):  # a gesture in the very first frames can miss the arrow
                    axis = _drag_arrow(page, camera, start, start_rotation, 0.15)
                    time.sleep(0.5)
                    with app.lock:
                        session.robot.update(session.q)
                        moved = float(axis @ (session.robot.position(frame) - start))
                    if moved > 0.05:
                        break
                assert moved > 0.05, f"the drag moved the hand {moved:.3f} m along its arrow"
                dragged_q = session.q.copy()
                page.screenshot(path=str(ARTIFACTS / "editor_after_drag.png"))

                page.get_by_role("button", name="Optimize pose").click()
                page.get_by_text("Pose optimization").wait_for(timeout=20_000)
                assert session.last_optimization is not None
                assert session.last_optimization["feasible"], session.last_optimization
                page.get_by_role("button", name="Back to edited pose").click()
                _wait(lambda: np.allclose(session.q, dragged_q), 10, "the edited pose back")

                page.get_by_role("button", name="Save").click()
                _wait(lambda: app.saves == 1, 15, "the save")
                page.get_by_text("Saved nominal pose").wait_for(timeout=10_000)
                page.screenshot(path=str(ARTIFACTS / "editor_saved.png"))
            finally:
                browser.close()
    finally:
        app.stop()

    saved = path.read_text()
    assert saved != original
    # only the edited pose's lines changed: the header comment and the other phase stay
    assert saved.splitlines()[0] == original.splitlines()[0]
    assert saved.split("- name: foot_on_step")[1] == original.split("- name: foot_on_step")[1]
    # the file reads back as the dragged pose
    from contactplan.model.robot import RobotModel
    from contactplan.plan.candidates import nominal_configurations

    reloaded = load_task(path)
    q = nominal_configurations(reloaded, RobotModel(reloaded.urdf_path, reloaded.robot))[0][0]
    assert np.max(np.abs(q[7:] - dragged_q[7:])) < 1e-4
    assert np.max(np.abs(q[:3] - dragged_q[:3])) < 1e-4
    assert (ARTIFACTS / "editor_saved.png").stat().st_size > 10_000
