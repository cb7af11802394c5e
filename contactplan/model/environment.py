"""The environment as geometry: named contact surfaces, regions on them, and signed distances.

Built from a validated `EnvironmentSpec`. Everything is expressed in the world frame.

Body poses
    A body's `position` is the centre of its primitive; its orientation is `rpy` = (roll,
    pitch, yaw) in the URDF convention, R = Rz(yaw) @ Ry(pitch) @ Rx(roll) (rotations about the
    fixed world axes x, then y, then z). A cylinder's axis is its local z; `length` is along it.

Surfaces
    Every face of every non-obstacle box is a surface named `<body>.<face>`; obstacle bodies
    (`obstacle: true`) are never contact surfaces, so they have none. The ground, when there is
    one, gives `ground.top` (origin (0, 0, height), half extents 1e3 m). A surface has a frame:
    origin at the face centre, rotation matrix R whose columns are (u axis, v axis, normal), the
    normal pointing out of the body (into the robot that touches it). Coordinates (u, v) on a
    surface are metres from the face centre along u and v. In the box frame (after the rpy):

    ======  =========  ======  ======  ======
    face    normal n   u axis  v axis  check
    ======  =========  ======  ======  ======
    top     +z         +x      +y      x × y = z
    bottom  -z         +x      -y      x × -y = -z
    front   +x         +y      +z      y × z = x
    back    -x         -y      +z      -y × z = -x
    left    +y         -x      +z      -x × z = y
    right   -y         +x      +z      x × z = -y
    ======  =========  ======  ======  ======

    Every frame is right-handed (u × v = n). The side faces all have v = +z of the box (up for an
    upright box), and u runs counter-clockwise seen from above.

Signed distances
    `Environment.signed_distance(points, radii)` is, for spheres of the given radii, the
    smallest signed distance to any body (exact point-box, point-cylinder and point-sphere
    distances; the ground plane gives z - height) minus the radius: negative means penetration.
    The gradient with respect to the sphere centre is that of the nearest body (unit length,
    pointing away from it), which is what a Gauss-Newton collision cost needs.
"""

from __future__ import annotations

from collections.abc import Collection, Iterable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from contactplan.spec.environment import FACES, BodySpec, EnvironmentSpec

FloatArray = NDArray[np.float64]

GROUND = "ground"
GROUND_HALF_EXTENT = 1.0e3
"""Half extent [m] of the `ground.top` surface: large enough to be unbounded in practice."""

_E = np.eye(3)
FACE_AXES: dict[str, tuple[FloatArray, FloatArray, FloatArray]] = {
    "top": (_E[0], _E[1], _E[2]),
    "bottom": (_E[0], -_E[1], -_E[2]),
    "front": (_E[1], _E[2], _E[0]),
    "back": (-_E[1], _E[2], -_E[0]),
    "left": (-_E[0], _E[2], _E[1]),
    "right": (_E[0], _E[2], -_E[1]),
}
"""Face -> (u, v, n) unit vectors in the box frame (see the module docstring)."""
assert tuple(FACE_AXES) == FACES


def rpy_matrix(rpy: ArrayLike) -> FloatArray:
    """Rotation matrix of URDF roll-pitch-yaw: Rz(yaw) @ Ry(pitch) @ Rx(roll)."""
    r, p, y = np.asarray(rpy, dtype=float)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


@dataclass(frozen=True, eq=False)
class Surface:
    """A planar rectangle the robot may touch: a box face or the ground."""

    name: str
    body: str
    origin: FloatArray
    rotation: FloatArray
    """Columns: u axis, v axis, outward normal (world frame)."""
    half_extents: tuple[float, float]
    friction: float

    @property
    def normal(self) -> FloatArray:
        """Outward unit normal (into the robot touching the surface)."""
        return self.rotation[:, 2].copy()

    @property
    def u_axis(self) -> FloatArray:
        return self.rotation[:, 0].copy()

    @property
    def v_axis(self) -> FloatArray:
        return self.rotation[:, 1].copy()

    def point(self, uv: ArrayLike) -> FloatArray:
        """World point(s) of surface coordinates `uv` ((2,) or (N, 2))."""
        uv = np.asarray(uv, dtype=float)
        return self.origin + uv @ self.rotation[:, :2].T

    def to_uv(self, xyz: ArrayLike) -> FloatArray:
        """Surface coordinates of the projection of world point(s) `xyz` ((3,) or (N, 3))."""
        xyz = np.asarray(xyz, dtype=float)
        return (xyz - self.origin) @ self.rotation[:, :2]

    def height(self, xyz: ArrayLike) -> FloatArray | float:
        """Signed distance of world point(s) from the surface plane, along the normal."""
        xyz = np.asarray(xyz, dtype=float)
        return (xyz - self.origin) @ self.rotation[:, 2]

    def closest(self, xyz: ArrayLike) -> FloatArray:
        """The point of the face (the rectangle, not its plane) nearest to world point `xyz`."""
        uv = np.clip(self.to_uv(xyz), -np.asarray(self.half_extents),
                     np.asarray(self.half_extents))
        return self.point(uv)

    def contains(self, uv: ArrayLike, margin: float = 0.0) -> bool | NDArray[np.bool_]:
        """Whether `uv` ((2,) or (N, 2)) lies on the face, at least `margin` from its edges."""
        uv = np.asarray(uv, dtype=float)
        half = np.asarray(self.half_extents) - margin
        inside = np.all(np.abs(uv) <= half + 1e-12, axis=-1)
        return bool(inside) if inside.ndim == 0 else inside


@dataclass(frozen=True, eq=False)
class Region:
    """An axis-aligned rectangle in a surface's (u, v) coordinates."""

    name: str
    surface: Surface
    center: FloatArray
    size: FloatArray

    @property
    def lower(self) -> FloatArray:
        return self.center - 0.5 * self.size

    @property
    def upper(self) -> FloatArray:
        return self.center + 0.5 * self.size

    def contains(self, uv: ArrayLike, margin: float = 0.0) -> bool | NDArray[np.bool_]:
        """Whether surface coordinates `uv` ((2,) or (N, 2)) lie in the region."""
        uv = np.asarray(uv, dtype=float)
        inside = np.all(
            (uv >= self.lower + margin - 1e-12) & (uv <= self.upper - margin + 1e-12), axis=-1
        )
        return bool(inside) if inside.ndim == 0 else inside

    def contains_on_surface(self) -> bool:
        """Whether the whole rectangle lies on its surface (a region hanging off is an error)."""
        corners = np.array([self.lower, self.upper, [self.lower[0], self.upper[1]]])
        return bool(np.all(self.surface.contains(corners)))

    def point(self, uv: ArrayLike) -> FloatArray:
        """World point(s) of surface coordinates `uv`."""
        return self.surface.point(uv)

    def corners(self) -> FloatArray:
        """The four world corners, counter-clockwise about the surface normal."""
        lo, hi = self.lower, self.upper
        uv = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        return self.surface.point(uv)


@dataclass(frozen=True, eq=False)
class Body:
    """A fixed primitive: box (full `size`), cylinder (`radius`, `length` along local z) or
    sphere (`radius`)."""

    name: str
    shape: Literal["box", "cylinder", "sphere"]
    position: FloatArray
    rotation: FloatArray
    size: FloatArray | None
    radius: float | None
    length: float | None
    friction: float
    obstacle: bool
    color: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)

    @classmethod
    def from_spec(cls, spec: BodySpec) -> Body:
        return cls(
            name=spec.name,
            shape=spec.shape,
            position=np.asarray(spec.position, dtype=float),
            rotation=rpy_matrix(spec.rpy),
            size=None if spec.size is None else np.asarray(spec.size, dtype=float),
            radius=spec.radius,
            length=spec.length,
            friction=spec.friction,
            obstacle=spec.obstacle,
            color=spec.color,
        )

    def signed_distance(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Exact signed distance of world points (N, 3) to this body and its gradient (N, 3)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        local = (p - self.position) @ self.rotation  # R^T (p - c), row-wise
        if self.shape == "box":
            assert self.size is not None
            d, g = _box_sdf(local[:, None, :], 0.5 * self.size[None, :])
        elif self.shape == "cylinder":
            assert self.radius is not None and self.length is not None
            d, g = _cylinder_sdf(
                local[:, None, :], np.array([self.radius]), np.array([0.5 * self.length])
            )
        else:
            assert self.radius is not None
            d, g = _sphere_sdf(local[:, None, :], np.array([self.radius]))
        return d[:, 0], g[:, 0, :] @ self.rotation.T


def _box_sdf_parts(local: FloatArray, half: FloatArray
                   ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """`_box_sdf`'s distance and the intermediates its gradient needs: q, outside, |outside|,
    distance."""
    q = np.abs(local) - half
    outside = np.maximum(q, 0.0)
    out_norm = np.linalg.norm(outside, axis=-1)
    q_max = q.max(axis=-1)
    return q, outside, out_norm, out_norm + np.minimum(q_max, 0.0)


def _cylinder_sdf_distance(local: FloatArray, radius: FloatArray, half_length: FloatArray
                           ) -> FloatArray:
    """`_cylinder_sdf`'s distance alone (the same operations)."""
    rho = np.linalg.norm(local[..., :2], axis=-1)
    a = rho - radius
    b = np.abs(local[..., 2]) - half_length
    out_norm = np.hypot(np.maximum(a, 0.0), np.maximum(b, 0.0))
    return out_norm + np.minimum(np.maximum(a, b), 0.0)


def _box_sdf(local: FloatArray, half: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Point-box signed distance in box frames: local (N, B, 3), half (B, 3) -> (N, B), grad."""
    q, outside, out_norm, dist = _box_sdf_parts(local, half)
    sign = np.where(local >= 0.0, 1.0, -1.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        grad_out = sign * outside / out_norm[..., None]
    axis = np.argmax(q, axis=-1)
    grad_in = np.take_along_axis(sign, axis[..., None], axis=-1) * np.eye(3)[axis]
    grad = np.where((out_norm > 0.0)[..., None], grad_out, grad_in)
    return dist, grad


def _cylinder_sdf(
    local: FloatArray, radius: FloatArray, half_length: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Point-cylinder signed distance (axis local z): local (N, B, 3) -> (N, B), grad (N, B, 3)."""
    rho = np.linalg.norm(local[..., :2], axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        radial = np.where(
            (rho > 0.0)[..., None],
            np.concatenate([local[..., :2] / rho[..., None], np.zeros_like(rho)[..., None]], -1),
            np.array([1.0, 0.0, 0.0]),
        )
    axial = np.zeros_like(local)
    axial[..., 2] = np.where(local[..., 2] >= 0.0, 1.0, -1.0)
    a = rho - radius
    b = np.abs(local[..., 2]) - half_length
    oa, ob = np.maximum(a, 0.0), np.maximum(b, 0.0)
    out_norm = np.hypot(oa, ob)
    dist = out_norm + np.minimum(np.maximum(a, b), 0.0)
    with np.errstate(invalid="ignore", divide="ignore"):
        grad_out = (oa[..., None] * radial + ob[..., None] * axial) / out_norm[..., None]
    grad_in = np.where((a >= b)[..., None], radial, axial)
    grad = np.where((out_norm > 0.0)[..., None], grad_out, grad_in)
    return dist, grad


def _sphere_sdf(local: FloatArray, radius: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Point-sphere signed distance: local (N, B, 3) offsets from centres -> (N, B), grad."""
    norm = np.linalg.norm(local, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        grad = np.where((norm > 0.0)[..., None], local / norm[..., None], np.array([0, 0, 1.0]))
    return norm - radius, grad


def _to_local(batch: _ShapeBatch, p: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Coordinates of points (N, 3) in every body frame of a batch, one (N, B) array per axis.

    The same products and sums, in the same order, as the einsum of `body_distances`; the
    all-pairs form of the per-pair arithmetic in `Environment._nearest_bodies` (its reference).
    """
    dx = p[:, 0:1] - batch.position[:, 0]
    dy = p[:, 1:2] - batch.position[:, 1]
    dz = p[:, 2:3] - batch.position[:, 2]
    rot = batch.rotation
    return tuple(  # type: ignore[return-value]
        (dx * rot[:, 0, i] + dy * rot[:, 1, i]) + dz * rot[:, 2, i] for i in range(3)
    )


def _box_distance(x: FloatArray, y: FloatArray, z: FloatArray, half: FloatArray) -> FloatArray:
    """`_box_sdf`'s distance, per coordinate array: (N, B) -> (N, B) (the all-pairs form of
    `_box_distance_pairs`)."""
    qx, qy, qz = np.abs(x) - half[:, 0], np.abs(y) - half[:, 1], np.abs(z) - half[:, 2]
    ox, oy, oz = np.maximum(qx, 0.0), np.maximum(qy, 0.0), np.maximum(qz, 0.0)
    out_norm = np.sqrt((ox * ox + oy * oy) + oz * oz)
    return out_norm + np.minimum(np.maximum(np.maximum(qx, qy), qz), 0.0)


def _box_distance_pairs(local: FloatArray, half: FloatArray) -> FloatArray:
    """`_box_distance` for single pairs: local (K, 3), half (K, 3) -> (K,), the same
    operations per element in fewer numpy calls."""
    q = np.abs(local) - half
    out = np.maximum(q, 0.0)
    out *= out
    out_norm = np.sqrt((out[:, 0] + out[:, 1]) + out[:, 2])
    return out_norm + np.minimum(np.maximum(np.maximum(q[:, 0], q[:, 1]), q[:, 2]), 0.0)


def _box_gradient(local: FloatArray, half: FloatArray) -> FloatArray:
    """`_box_sdf`'s gradient (body frame) for single pairs: local (K, 3), half (K, 3).

    The same operations on the same (K, 3) values, minus the distance and the error-state
    context that `_box_sdf` needs for its broadcast shapes; it runs every optimizer iteration.
    """
    q = np.abs(local) - half
    outside = np.maximum(q, 0.0)
    out_norm = np.sqrt(np.add.reduce(outside * outside, axis=-1))  # what np.linalg.norm does
    sign = np.where(local >= 0.0, 1.0, -1.0)
    positive = (out_norm > 0.0)[:, None]
    grad_out = np.divide(sign * outside, out_norm[:, None], out=np.zeros(local.shape),
                         where=positive)
    axis = np.argmax(q, axis=-1)
    grad_in = sign[np.arange(len(axis)), axis][:, None] * _EYE[axis]
    return np.where(positive, grad_out, grad_in)


_EYE = np.eye(3)


def _cylinder_distance(
    x: FloatArray, y: FloatArray, z: FloatArray, radius: FloatArray, half_length: FloatArray
) -> FloatArray:
    """`_cylinder_sdf`'s distance, per coordinate array: (N, B) -> (N, B)."""
    a = np.sqrt(x * x + y * y) - radius
    b = np.abs(z) - half_length
    out_norm = np.hypot(np.maximum(a, 0.0), np.maximum(b, 0.0))
    return out_norm + np.minimum(np.maximum(a, b), 0.0)


def _cylinder_gradient(
    x: FloatArray, y: FloatArray, z: FloatArray, radius: FloatArray, half_length: FloatArray
) -> FloatArray:
    """`_cylinder_sdf`'s gradient (body frame) for single pairs: x, y, z, radius (K,).

    The same operations on the same values as `_cylinder_sdf`, per component.
    """
    rho = np.sqrt(x * x + y * y)
    round_ = rho > 0.0
    k = len(x)
    # the three components at once: radial = (rx, ry, 0), axial = (0, 0, az), every element
    # computed by the same operations as one component at a time (0.0 for the absent terms)
    radial = np.zeros((k, 3))
    radial[:, 0] = 1.0  # (1, 0, 0) on the axis
    np.divide(x, rho, out=radial[:, 0], where=round_)
    np.divide(y, rho, out=radial[:, 1], where=round_)
    axial = np.zeros((k, 3))
    axial[:, 2] = np.where(z >= 0.0, 1.0, -1.0)
    a = rho - radius
    b = np.abs(z) - half_length
    oa, ob = np.maximum(a, 0.0), np.maximum(b, 0.0)
    out_norm = np.hypot(oa, ob)
    positive = (out_norm > 0.0)[:, None]
    grad_out = np.divide(oa[:, None] * radial + ob[:, None] * axial, out_norm[:, None],
                         out=np.zeros((k, 3)), where=positive)
    grad_in = np.where((a >= b)[:, None], radial, axial)
    return np.where(positive, grad_out, grad_in)


def _sphere_gradient(x: FloatArray, y: FloatArray, z: FloatArray) -> FloatArray:
    """`_sphere_sdf`'s gradient for single pairs."""
    _, grad = _sphere_sdf(np.column_stack([x, y, z])[:, None, :], np.zeros(1))
    return grad[:, 0, :]


@dataclass(frozen=True)
class DistanceQuery:
    """Result of a signed-distance query for N spheres."""

    distance: FloatArray
    """(N,) smallest signed distance to any considered body, minus the sphere radius [m]."""
    gradient: FloatArray
    """(N, 3) gradient of `distance` with respect to the sphere centre (unit vectors)."""
    body: list[str | None]
    """Name of the nearest body per sphere (`ground` for the ground; None if nothing)."""


@dataclass(frozen=True, eq=False)
class NearestBodies:
    """Result of `Environment.nearest`: distances now, gradients for the spheres asked for.

    An optimizer needs the gradient of the few spheres within its margin only; computing it
    for all of them cost more than the distances.
    """

    environment: Environment
    distance: FloatArray
    """(N,) smallest signed distance to any considered body, minus the sphere radius [m]."""
    pairs: FloatArray
    """(M, N) distance of each (body, sphere) pair not excluded (else inf)."""
    local: FloatArray
    """(bodies, N, 3) body-frame coordinates, valid for each sphere's nearest body."""

    @cached_property
    def column(self) -> NDArray[np.intp]:
        """(N,) nearest body as an index into `distance_names` (meaningless where inf)."""
        if not len(self.pairs):  # nothing to be near
            return np.zeros(len(self.distance), dtype=np.intp)
        return np.argmin(self.pairs, axis=0)

    def columns(self, rows: NDArray[np.intp]) -> NDArray[np.intp]:
        """`column[rows]`, for a few rows without the argmin over every sphere."""
        if "column" in self.__dict__ or not len(self.pairs):
            return self.column[rows]
        return np.argmin(self.pairs[:, rows], axis=0)

    def gradient(self, rows: ArrayLike | None = None) -> FloatArray:
        """(K, 3) gradients of `distance` for `rows` (default: every sphere); zero where inf."""
        env = self.environment
        index = np.arange(len(self.distance)) if rows is None else np.asarray(rows, dtype=np.intp)
        grad = np.zeros((len(index), 3))
        if not len(env._column_kind):  # nothing to be near
            return grad
        best = self.columns(index)
        ok = np.isfinite(self.distance[index])
        kind = env._column_kind[best]  # shape batch of the nearest body, len(batches) = ground
        if not ok.all():
            kind[~ok] = -1
        start = 0
        for k, (shape, batch) in enumerate(env._batches.items()):
            sel = np.flatnonzero(kind == k)
            if len(sel):
                column = best[sel]
                b = column - start  # position in the shape batch
                xyz = self.local[column, index[sel]]
                if shape == "box":
                    g = _box_gradient(xyz, batch.params[0][b])
                elif shape == "cylinder":
                    g = _cylinder_gradient(xyz[:, 0], xyz[:, 1], xyz[:, 2], batch.params[0][b],
                                           batch.params[1][b])
                else:
                    g = _sphere_gradient(xyz[:, 0], xyz[:, 1], xyz[:, 2])
                grad[sel] = np.einsum("nij,nj->ni", batch.rotation[b], g)
            start += len(batch.names)
        if env.ground_height is not None:
            grad[kind == len(env._batches), 2] = 1.0
        return grad

    def names(self) -> list[str | None]:
        """Name of the nearest body per sphere (None where nothing was considered)."""
        names = self.environment.distance_names
        return [names[j] if ok else None
                for j, ok in zip(self.column.tolist(), np.isfinite(self.distance).tolist(),
                                 strict=True)]


BOUND_SLACK = 1e-6
"""[m] added to an upper bound a lower bound is compared with when distance bounds skip work
(the optimizer's `_FarBounds`): rounding in the moved bounds is ~1e-15 m per query, so what
could be the nearest is never skipped; what is within a micrometre of it is merely computed for
nothing."""


@dataclass(frozen=True, eq=False)
class _ShapeBatch:
    """Bodies of one shape stacked for vectorized distance queries."""

    names: list[str]
    position: FloatArray  # (B, 3)
    rotation: FloatArray  # (B, 3, 3)
    params: tuple[FloatArray, ...]  # per-shape dimension arrays, each (B,) or (B, 3)


@dataclass(eq=False)
class Environment:
    """Bodies, named surfaces and regions of one environment file, with distance queries."""

    name: str
    bodies: dict[str, Body]
    ground_height: float | None
    ground_friction: float | None
    surfaces: dict[str, Surface] = field(default_factory=dict)
    regions: dict[str, Region] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._batches = self._make_batches()
        # every body in column order, for one local-frame transform of all of them at once
        batches = list(self._batches.values())
        self._all_bodies = _ShapeBatch(
            names=[n for b in batches for n in b.names],
            position=np.concatenate([np.zeros((0, 3))] + [b.position for b in batches]),
            rotation=np.concatenate([np.zeros((0, 3, 3))] + [b.rotation for b in batches]),
            params=(),
        )
        # per body (column order): position (3) and rotation entries R[j, i] at 3 + 3 j + i,
        # gathered per pair by one fancy index
        self._frames = np.concatenate(
            [self._all_bodies.position, self._all_bodies.rotation.reshape(-1, 9)], axis=1)
        self._column_kind = np.array(  # per distance column: its shape batch (ground: last)
            [k for k, b in enumerate(self._batches.values()) for _ in b.names]
            + [len(self._batches)] * (self.ground_height is not None), dtype=np.intp)
        self._skip_cache: dict[int, tuple[NDArray[np.bool_], NDArray[np.intp]]] = {}
        self._batch_edges = np.cumsum([0] + [len(b.names) for b in batches])  # column ranges
        self.distance_names: list[str] = [n for b in self._batches.values() for n in b.names]
        """Column order of `body_distances` (bodies by shape, then `ground`)."""
        if self.ground_height is not None:
            self.distance_names.append(GROUND)

    @classmethod
    def from_spec(cls, spec: EnvironmentSpec) -> Environment:
        """Build the model; raises ValueError on duplicate names or unknown region surfaces."""
        bodies: dict[str, Body] = {}
        for body_spec in spec.bodies:
            if body_spec.name in bodies or body_spec.name == GROUND:
                raise ValueError(f"body name '{body_spec.name}' is used twice or is reserved")
            bodies[body_spec.name] = Body.from_spec(body_spec)
        surfaces: dict[str, Surface] = {}
        for body in bodies.values():
            if body.shape == "box" and not body.obstacle:
                for face in FACES:
                    surface = box_face(body, face)
                    surfaces[surface.name] = surface
        ground = spec.ground
        if ground is not None:
            surfaces[f"{GROUND}.top"] = Surface(
                name=f"{GROUND}.top",
                body=GROUND,
                origin=np.array([0.0, 0.0, ground.height]),
                rotation=np.eye(3),
                half_extents=(GROUND_HALF_EXTENT, GROUND_HALF_EXTENT),
                friction=ground.friction,
            )
        regions: dict[str, Region] = {}
        for region_name, region_spec in spec.regions.items():
            if region_spec.surface not in surfaces:
                raise ValueError(
                    f"region '{region_name}': unknown surface '{region_spec.surface}' "
                    f"(known: {', '.join(sorted(surfaces))})"
                )
            regions[region_name] = Region(
                name=region_name,
                surface=surfaces[region_spec.surface],
                center=np.asarray(region_spec.center, dtype=float),
                size=np.asarray(region_spec.size, dtype=float),
            )
        return cls(
            name=spec.name,
            bodies=bodies,
            ground_height=None if ground is None else ground.height,
            ground_friction=None if ground is None else ground.friction,
            surfaces=surfaces,
            regions=regions,
        )

    @property
    def obstacles(self) -> dict[str, Body]:
        """Bodies marked `obstacle: true` (to avoid, never to touch)."""
        return {name: body for name, body in self.bodies.items() if body.obstacle}

    def surface(self, name: str) -> Surface:
        """The surface `name`, with a helpful error listing the known ones."""
        try:
            return self.surfaces[name]
        except KeyError:
            raise KeyError(
                f"unknown surface '{name}' (known: {', '.join(sorted(self.surfaces))})"
            ) from None

    def problems(self) -> list[str]:
        """Human-readable consistency problems (regions off their surfaces); empty if none."""
        return [
            f"region '{r.name}' extends beyond its surface '{r.surface.name}'"
            for r in self.regions.values()
            if not r.contains_on_surface()
        ]

    # ----------------------------------------------------------------- signed distances

    def _make_batches(self) -> dict[str, _ShapeBatch]:
        batches: dict[str, _ShapeBatch] = {}
        for shape in ("box", "cylinder", "sphere"):
            group = [b for b in self.bodies.values() if b.shape == shape]
            if not group:
                continue
            params: tuple[FloatArray, ...]
            if shape == "box":
                params = (0.5 * np.array([b.size for b in group], dtype=float),)
            elif shape == "cylinder":
                params = (
                    np.array([b.radius for b in group], dtype=float),
                    0.5 * np.array([b.length for b in group], dtype=float),
                )
            else:
                params = (np.array([b.radius for b in group], dtype=float),)
            batches[shape] = _ShapeBatch(
                names=[b.name for b in group],
                position=np.array([b.position for b in group]),
                rotation=np.array([b.rotation for b in group]),
                params=params,
            )
        return batches

    def body_distances(self, points: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Signed distance of every point (N, 3) to every body: (N, M) and gradients (N, M, 3),
        columns in `distance_names` order."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        dists: list[FloatArray] = []
        grads: list[FloatArray] = []
        for shape, batch in self._batches.items():
            # local[n, b] = R_b^T (p_n - c_b)
            local = np.einsum("bji,nbj->nbi", batch.rotation, p[:, None, :] - batch.position)
            if shape == "box":
                d, g = _box_sdf(local, batch.params[0])
            elif shape == "cylinder":
                d, g = _cylinder_sdf(local, batch.params[0], batch.params[1])
            else:
                d, g = _sphere_sdf(local, batch.params[0])
            dists.append(d)
            grads.append(np.einsum("bij,nbj->nbi", batch.rotation, g))
        if self.ground_height is not None:
            dists.append((p[:, 2] - self.ground_height)[:, None])
            grads.append(np.broadcast_to(np.array([0.0, 0.0, 1.0]), (len(p), 1, 3)))
        if not dists:
            return np.zeros((len(p), 0)), np.zeros((len(p), 0, 3))
        return np.concatenate(dists, axis=1), np.concatenate(grads, axis=1)

    def body_distance_matrix(self, points: ArrayLike) -> FloatArray:
        """`body_distances` without the gradients: the same distances to the last bit (the
        same operations), for callers that only rank pairs (`ExactCollision`'s bounds)."""
        p = np.atleast_2d(np.asarray(points, dtype=float))
        dists: list[FloatArray] = []
        for shape, batch in self._batches.items():
            local = np.einsum("bji,nbj->nbi", batch.rotation, p[:, None, :] - batch.position)
            if shape == "box":
                d = _box_sdf_parts(local, batch.params[0])[3]
            elif shape == "cylinder":
                d = _cylinder_sdf_distance(local, batch.params[0], batch.params[1])
            else:
                d = np.linalg.norm(local, axis=-1) - batch.params[0]
            dists.append(d)
        if self.ground_height is not None:
            dists.append((p[:, 2] - self.ground_height)[:, None])
        if not dists:
            return np.zeros((len(p), 0))
        return np.concatenate(dists, axis=1)

    def exclusion_mask(
        self,
        n: int,
        exclude: Collection[str] = (),
        exclude_per_point: Sequence[Iterable[str]] | None = None,
    ) -> NDArray[np.bool_]:
        """(n, M) mask of the bodies ignored per point, columns in `distance_names` order.

        What `query` builds from its name arguments; a caller that asks the same question many
        times (an optimizer, every iteration) builds it once and passes it as `excluded`.
        """
        unknown = set(exclude) - set(self.distance_names)
        if exclude_per_point is not None:
            if len(exclude_per_point) != n:
                raise ValueError("exclude_per_point needs one entry per point")
            for names in exclude_per_point:
                unknown |= set(names) - set(self.distance_names)
        if unknown:
            raise KeyError(f"unknown bodies to exclude: {sorted(unknown)}")
        column = {name: j for j, name in enumerate(self.distance_names)}
        mask = np.zeros((n, len(self.distance_names)), dtype=bool)
        mask[:, [column[name] for name in exclude]] = True
        if exclude_per_point is not None:
            for i, names in enumerate(exclude_per_point):
                mask[i, [column[name] for name in names]] = True
        return mask

    def nearest(
        self,
        points: ArrayLike,
        radii: ArrayLike | float = 0.0,
        excluded: NDArray[np.bool_] | None = None,
    ) -> NearestBodies:
        """Distance of each sphere to its nearest body; gradients on request (`gradient`).

        `excluded` is an (N, M) mask from `exclusion_mask`. Distances are computed for the
        (sphere, body) pairs it keeps (`_nearest_bodies`), with the arithmetic
        of `body_distances`, so both give the same nearest distances to the last bit. The
        body-frame coordinates kept for `gradient` are valid for each sphere's nearest body.
        """
        p = points
        if not (type(p) is np.ndarray and p.dtype == np.float64 and p.ndim == 2):
            p = np.atleast_2d(np.asarray(points, dtype=float))
        n = len(p)
        r = np.asarray(radii, dtype=float)
        if r.shape not in ((), (n,)):
            r = np.broadcast_to(r, (n,))  # raises on a wrong count
        m = len(self.distance_names)
        if m == 0:
            return NearestBodies(self, np.full(n, np.inf), np.zeros((0, n)), np.zeros((0, n, 3)))
        bodies = len(self._all_bodies.names)
        d = np.full((m, n), np.inf)  # transposed: reductions over bodies run along rows
        local = np.empty((bodies, n, 3))
        if self.ground_height is not None:
            d[bodies] = p[:, 2] - self.ground_height
            if excluded is not None:
                d[bodies, excluded[:, bodies]] = np.inf
        if bodies:
            self._nearest_bodies(p, excluded, d, local)
        # the smallest value of each column is the one at its argmin: the nearest bodies
        # themselves (`column`) are found only if asked for
        return NearestBodies(self, d.min(axis=0) - r, d, local)

    def _kept_pairs(self, excluded: NDArray[np.bool_], n: int) -> NDArray[np.intp]:
        """The (body, point) pairs `excluded` keeps, as flat indices into a (bodies, N) array
        (body-major).

        Kept for a read-only mask (the optimizer's, asked about every iteration): nothing can
        change it behind the cache's back.
        """
        cached = self._skip_cache.get(id(excluded))
        if cached is not None and cached[0] is excluded:
            return cached[1]
        pairs = (~excluded[:, :len(self._all_bodies.names)].T).reshape(-1).nonzero()[0]
        if not excluded.flags.writeable:
            if len(self._skip_cache) >= 256:
                self._skip_cache.clear()
            self._skip_cache[id(excluded)] = (excluded, pairs)
        return pairs

    def _nearest_bodies(self, p: FloatArray, excluded: NDArray[np.bool_] | None, d: FloatArray,
                        local: FloatArray) -> None:
        """Fill `d` (M, N) with the exact distance of every (body, point) pair `excluded`
        keeps, `local` (bodies, N, 3) with their body-frame coordinates; excluded pairs stay
        inf.

        Computed pairs get the same products and sums, in the same order, as `_to_local` and
        `_box_distance` (etc.) on all pairs, so the nearest body and its distance are the same
        to the last bit. (Bounds that skipped the pairs farther than another body of the same
        point saved nothing once the optimizer queried only the spheres near its margin, a
        few dozen points a call: every pair is computed.)
        """
        n, bodies = len(p), len(self._all_bodies.names)
        pairs = np.arange(bodies * n) if excluded is None else self._kept_pairs(excluded, n)
        if not len(pairs):
            return
        cols = pairs // n
        frame = self._frames[cols]
        offset = p[pairs - cols * n] - frame[:, :3]
        rotation = frame[:, 3:].reshape(-1, 3, 3)
        # _to_local's products and sums: x_i = (dx R_0i + dy R_1i) + dz R_2i
        xyz = (offset[:, 0:1] * rotation[:, 0] + offset[:, 1:2] * rotation[:, 1]) \
            + offset[:, 2:3] * rotation[:, 2]
        dist = np.empty(len(pairs))
        start = 0
        edges = np.searchsorted(cols, self._batch_edges).tolist()  # each batch's pair slice
        for (shape, batch), lo, hi in zip(self._batches.items(), edges, edges[1:], strict=False):
            stop = start + len(batch.names)
            if hi > lo:
                b = cols[lo:hi] - start
                part = xyz[lo:hi]
                if shape == "box":
                    dist[lo:hi] = _box_distance_pairs(part, batch.params[0][b])
                elif shape == "cylinder":
                    dist[lo:hi] = _cylinder_distance(part[:, 0], part[:, 1], part[:, 2],
                                                     batch.params[0][b], batch.params[1][b])
                else:
                    x, y, z = part[:, 0], part[:, 1], part[:, 2]
                    dist[lo:hi] = np.sqrt((x * x + y * y) + z * z) - batch.params[0][b]
            start = stop
        d.reshape(-1)[pairs] = dist  # the body rows of `d` come first, as the pairs
        local.reshape(-1, 3)[pairs] = xyz

    def query(
        self,
        points: ArrayLike,
        radii: ArrayLike | float = 0.0,
        exclude: Collection[str] = (),
        exclude_per_point: Sequence[Iterable[str]] | None = None,
        excluded: NDArray[np.bool_] | None = None,
    ) -> DistanceQuery:
        """Nearest-body signed distance of spheres (centres (N, 3), radii (N,) or scalar).

        `exclude` names bodies (or `ground`) ignored for every sphere, e.g. the seat the pelvis
        sits on; `exclude_per_point[i]` adds names ignored for sphere i only; `excluded` is an
        (N, M) mask from `exclusion_mask` (replaces both). With nothing left to collide with,
        the distance is +inf and the gradient zero.
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        n = len(p)
        if excluded is None:
            excluded = self.exclusion_mask(n, exclude, exclude_per_point)
        found = self.nearest(p, radii, excluded)
        return DistanceQuery(found.distance, found.gradient(), found.names())

    def signed_distance(
        self,
        points: ArrayLike,
        radii: ArrayLike | float = 0.0,
        exclude: Collection[str] = (),
        exclude_per_point: Sequence[Iterable[str]] | None = None,
    ) -> FloatArray:
        """(N,) smallest signed distance from each sphere to the environment [m]."""
        return self.query(points, radii, exclude, exclude_per_point).distance

    def signed_distance_gradient(
        self,
        points: ArrayLike,
        radii: ArrayLike | float = 0.0,
        exclude: Collection[str] = (),
        exclude_per_point: Sequence[Iterable[str]] | None = None,
    ) -> FloatArray:
        """(N, 3) gradient of `signed_distance` with respect to the sphere centres."""
        return self.query(points, radii, exclude, exclude_per_point).gradient


def box_face(body: Body, face: str) -> Surface:
    """The surface frame of one face of a box body (see the module docstring)."""
    if body.shape != "box" or body.size is None:
        raise ValueError(f"body '{body.name}' is not a box")
    u, v, n = FACE_AXES[face]
    half = 0.5 * body.size
    rotation = body.rotation @ np.column_stack([u, v, n])
    origin = body.position + body.rotation @ (n * half)
    half_extents = (float(np.abs(u) @ half), float(np.abs(v) @ half))
    return Surface(
        name=f"{body.name}.{face}",
        body=body.name,
        origin=origin,
        rotation=rotation,
        half_extents=half_extents,
        friction=body.friction,
    )
