"""Offscreen snapshots with PyBullet's TinyRenderer (no display, no GPU needed)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet as p

from contactplan.emulator.world import RobotBody, build_environment
from contactplan.spec.environment import EnvironmentSpec


@dataclass(frozen=True)
class Camera:
    """An orbit camera: looks at `target` from `distance`, yaw/pitch in degrees."""

    target: tuple[float, float, float] = (0.0, 0.0, 0.8)
    distance: float = 3.0
    yaw: float = 45.0  # [deg] about world z
    pitch: float = -20.0  # [deg] negative looks down
    fov: float = 60.0  # [deg] vertical field of view
    near: float = 0.05
    far: float = 50.0


def render(cid: int, width: int, height: int, camera: Camera) -> np.ndarray:
    """RGB image (height, width, 3) uint8 of the client's current scene."""
    view = p.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=camera.target,
        distance=camera.distance,
        yaw=camera.yaw,
        pitch=camera.pitch,
        roll=0.0,
        upAxisIndex=2,
        physicsClientId=cid,
    )
    proj = p.computeProjectionMatrixFOV(
        camera.fov, width / height, camera.near, camera.far, physicsClientId=cid
    )
    _, _, rgba, _, _ = p.getCameraImage(
        width,
        height,
        viewMatrix=view,
        projectionMatrix=proj,
        renderer=p.ER_TINY_RENDERER,
        physicsClientId=cid,
    )
    return np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()


def render_configuration(
    urdf: str | Path,
    environment: EnvironmentSpec | None,
    q: np.ndarray,
    camera: Camera,
    width: int = 640,
    height: int = 480,
) -> np.ndarray:
    """Snapshot of the robot at `q` (pinocchio convention) in a separate client, no physics."""
    cid = p.connect(p.DIRECT)
    try:
        if environment is not None:
            build_environment(cid, environment)
        robot = RobotBody.load(cid, urdf)
        robot.place(np.asarray(q, dtype=float))
        return render(cid, width, height, camera)
    finally:
        p.disconnect(physicsClientId=cid)


def render_configurations(
    urdf: str | Path,
    environment: EnvironmentSpec | None,
    configurations: list[np.ndarray],
    cameras: list[Camera],
    width: int = 640,
    height: int = 480,
) -> list[np.ndarray]:
    """`render_configuration` of each configuration with its camera, in one client: the scene
    is built and the robot loaded once (loading the URDF's meshes is most of a snapshot's
    time), then the robot is placed at each configuration in turn (`place` resets the base
    and every joint), so the images are the same."""
    cid = p.connect(p.DIRECT)
    try:
        if environment is not None:
            build_environment(cid, environment)
        robot = RobotBody.load(cid, urdf)
        images = []
        for q, camera in zip(configurations, cameras, strict=True):
            robot.place(np.asarray(q, dtype=float))
            images.append(render(cid, width, height, camera))
        return images
    finally:
        p.disconnect(physicsClientId=cid)
