"""The 3-D scene of the editor page in viser: the environment, the robot, contact targets.

The robot is drawn from its URDF's visual primitives (boxes, cylinders, spheres) through
pinocchio's geometry model, one scene node per primitive, re-posed after every IK step; the
environment's bodies are drawn once. Everything is in the world frame (z up).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import viser

from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel
from contactplan.plan.problem import ContactTarget
from contactplan.spec.task import ViewSpec

TARGET_COLOR = (40, 170, 80)
CAST_SHADOWS = False
OFF_TARGET_COLOR = (220, 60, 40)


def _rgb(color: tuple[float, ...]) -> tuple[int, int, int]:
    r, g, b = (int(round(255 * min(max(c, 0.0), 1.0))) for c in color[:3])
    return r, g, b


def _wxyz(rotation: np.ndarray) -> np.ndarray:
    x, y, z, w = pin.Quaternion(np.asarray(rotation)).coeffs()
    return np.array([w, x, y, z])


def configure_lighting(server: viser.ViserServer) -> None:
    """Plain lights instead of viser's image-based environment map: prefiltering that map
    stalls software WebGL (headless browsers, remote desktops) for about ten seconds."""
    server.scene.configure_environment_map(None)
    server.scene.add_light_hemisphere("/lights/sky", sky_color=(255, 255, 255),
                                      ground_color=(120, 120, 130), intensity=1.6)


def draw_environment(server: viser.ViserServer, env: Environment) -> None:
    """Every body of the environment, and a grid on the ground plane."""
    if env.ground_height is not None:
        server.scene.add_grid("/environment/ground", width=8.0, height=8.0, cell_size=0.25,
                              section_size=1.0, position=(0.0, 0.0, env.ground_height))
    for body in env.bodies.values():
        name = f"/environment/{body.name}"
        color = _rgb(body.color)
        opacity = float(body.color[3]) if len(body.color) > 3 and body.color[3] < 1 else None
        pose = {"position": body.position, "wxyz": _wxyz(body.rotation)}
        if body.shape == "box":
            assert body.size is not None
            server.scene.add_box(name, color=color, dimensions=tuple(body.size),
                                 opacity=opacity, **pose)
        elif body.shape == "cylinder":
            assert body.radius is not None and body.length is not None
            server.scene.add_cylinder(name, radius=body.radius, height=body.length,
                                      color=color, opacity=opacity, **pose)
        else:
            assert body.radius is not None
            server.scene.add_icosphere(name, radius=body.radius, color=color,
                                       opacity=opacity, **pose)


class RobotView:
    """The robot's visual primitives as scene nodes, posed from a configuration."""

    def __init__(self, server: viser.ViserServer, robot: RobotModel) -> None:
        self.server = server
        self.robot = robot
        self.geometry = pin.buildGeomFromUrdf(robot.model, str(robot.urdf_path),
                                              pin.GeometryType.VISUAL)
        self.geometry_data = self.geometry.createData()
        self.nodes: list[viser.SceneNodeHandle | None] = []
        for i, obj in enumerate(self.geometry.geometryObjects):
            self.nodes.append(self._add(f"/robot/{i:02d}_{obj.name}", obj))

    def _add(self, name: str, obj: pin.GeometryObject) -> viser.SceneNodeHandle | None:
        shape = obj.geometry
        kind = type(shape).__name__
        # the URDF's material colour; no shadows: software WebGL (headless browsers, remote
        # desktops) redraws a shadow map of 50 moving primitives too slowly to drag smoothly
        style = {"color": _rgb(tuple(obj.meshColor)), "cast_shadow": CAST_SHADOWS,
                 "receive_shadow": False}
        if kind == "Box":
            return self.server.scene.add_box(name, dimensions=tuple(2 * np.asarray(shape.halfSide)),
                                             **style)
        if kind == "Cylinder":
            return self.server.scene.add_cylinder(name, radius=float(shape.radius),
                                                  height=2 * float(shape.halfLength), **style)
        if kind == "Sphere":
            return self.server.scene.add_icosphere(name, radius=float(shape.radius),
                                                   subdivisions=2, **style)
        return None  # meshes and other shapes: not drawn (the robots here use primitives)

    def update(self, q: np.ndarray) -> None:
        """Pose every primitive at q."""
        self.robot.update(q)
        pin.updateGeometryPlacements(self.robot.model, self.robot.data, self.geometry,
                                     self.geometry_data)
        with self.server.atomic():
            for node, placement in zip(self.nodes, self.geometry_data.oMg, strict=True):
                if node is not None:
                    node.position = placement.translation.copy()
                    node.wxyz = _wxyz(placement.rotation)


class ContactMarkers:
    """A small sphere on each fixed contact target; green on target, red when off."""

    def __init__(self, server: viser.ViserServer, contacts: list[ContactTarget]) -> None:
        self.server = server
        self.contacts = contacts
        self.markers: dict[int, viser.IcosphereHandle] = {}
        for k, contact in enumerate(contacts):
            if contact.position is not None:
                self.markers[k] = self._marker(k, TARGET_COLOR)

    def _marker(self, k: int, color: tuple[int, int, int]) -> viser.IcosphereHandle:
        c = self.contacts[k]
        assert c.position is not None
        return self.server.scene.add_icosphere(f"/contacts/{k}_{c.name}", radius=0.02,
                                               color=color, position=c.position,
                                               subdivisions=2)

    def update(self, errors: list[float], tolerance: float) -> None:
        for k, marker in self.markers.items():
            marker.color = TARGET_COLOR if errors[k] <= tolerance else OFF_TARGET_COLOR


def view_camera(view: ViewSpec, target: np.ndarray) -> np.ndarray:
    """Camera position of the task's view (yaw/pitch/distance about the pelvis, PyBullet's
    convention, so the page opens on the same picture as the plan snapshots)."""
    yaw, pitch = np.radians(view.yaw), np.radians(view.pitch)
    offset = view.distance * np.array([np.cos(pitch) * np.sin(yaw),
                                       -np.cos(pitch) * np.cos(yaw), -np.sin(pitch)])
    return np.asarray(target, dtype=float) + offset
