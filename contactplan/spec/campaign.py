"""The campaign file: what a robustness campaign randomizes, and how much.

Every range is drawn uniformly, independently per trial, from the trial's seed, so a trial is
reproducible alone. Nothing here is robot- or scene-specific: bodies and points are named as
the environment and robot files name them, and the defaults apply to whatever the task
touches. The controller never sees a drawn value; it only sees the sensors.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, model_validator

from contactplan.spec.base import NonNegative, Positive, Spec
from contactplan.spec.errors import Problem, SpecError, closest
from contactplan.spec.project import LoadedTask
from contactplan.spec.validate import validate_source
from contactplan.spec.yaml_source import load_yaml

GROUND_NAME = "ground"  # the ground plane's body name (environment files have no body so named)

Fraction = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False)]
NonNegativeVec3 = tuple[NonNegative, NonNegative, NonNegative]


class Interval(Spec):
    """A closed interval [low, high] to draw from uniformly; `[low, high]` also reads."""

    low: NonNegative = Field(description="lower end")
    high: NonNegative = Field(description="upper end")

    @model_validator(mode="before")
    @classmethod
    def _from_pair(cls, value: Any) -> Any:
        if isinstance(value, list | tuple) and len(value) == 2:
            return {"low": value[0], "high": value[1]}
        return value

    @model_validator(mode="after")
    def _ordered(self) -> Interval:
        if self.low > self.high:
            raise ValueError("low must not exceed high")
        return self


def _interval(low: float, high: float) -> Interval:
    return Interval(low=low, high=high)


class ModelErrorSpec(Spec):
    """Differences between the robot's model (which the controller uses) and the emulator."""

    mass_error: Annotated[float, Field(ge=0.0, lt=1.0)] = Field(
        0.05, description="each link's mass is scaled by 1 + u, u in [-e, e] (inertia too) [-]"
    )
    common_mass_error: Annotated[float, Field(ge=0.0, lt=1.0)] = Field(
        0.0,
        description="all links' masses are also scaled together by 1 + u, u in [-e, e]: a "
        "systematic error (the per-link errors mostly average out in the total mass) [-]",
    )
    com_offset: NonNegative = Field(
        0.02, description="each link's centre of mass moves by up to this along each axis [m]"
    )
    joint_friction: Interval = Field(
        _interval(0.0, 0.01),
        description="Coulomb friction torque of each joint, as a share of its effort limit [-]",
    )
    joint_damping: Interval = Field(
        _interval(0.0, 0.2), description="viscous damping of each joint [N m s/rad]"
    )


class FrictionSpec(Spec):
    """Friction coefficients of the environment bodies the robot touches."""

    bodies: list[str] | None = Field(
        None,
        description="environment bodies (or 'ground'); default: every body a contact of "
        "the task lies on",
    )
    range: Interval = Field(_interval(0.5, 1.0), description="Coulomb friction coefficient [-]")


class PlacementSpec(Spec):
    """Where the environment really is, relative to where the plan assumed it.

    The default bodies are those the task's contacts lie on, except the ones under the feet
    at the start: the start surface is the reference the others are misplaced against. A body
    moved into the robot's start pose lifts the robot clear (it settles during `settle`).
    """

    bodies: list[str] | None = Field(
        None,
        description="environment bodies to misplace; default: every contact body but "
        "those the feet start on",
    )
    position: NonNegativeVec3 = Field(
        (0.02, 0.02, 0.02), description="offset of each body's centre up to this per axis [m]"
    )
    yaw: NonNegative = Field(0.03, description="rotation about the vertical up to this [rad]")


class SensorErrorSpec(Spec):
    """Sensor noise (white, sigma) and per-trial constant biases (uniform up to the bound)."""

    imu_orientation_sigma: NonNegative = Field(0.002, description="IMU attitude noise [rad]")
    imu_gyro_sigma: NonNegative = Field(0.002, description="gyro noise [rad/s]")
    imu_gyro_bias: NonNegative = Field(0.002, description="gyro bias bound, each axis [rad/s]")
    imu_accel_sigma: NonNegative = Field(0.05, description="accelerometer noise [m/s^2]")
    imu_accel_bias: NonNegative = Field(
        0.05, description="accelerometer bias bound, each axis [m/s^2]"
    )
    joint_position_sigma: NonNegative = Field(2.0e-4, description="encoder noise [rad]")
    joint_velocity_sigma: NonNegative = Field(0.01, description="joint velocity noise [rad/s]")
    joint_torque_sigma: NonNegative = Field(0.5, description="joint torque noise [N m]")
    foot_force_sigma: NonNegative = Field(5.0, description="foot F/T force noise, per axis [N]")
    foot_torque_sigma: NonNegative = Field(0.5, description="foot F/T torque noise, per axis [N m]")


class LatencySpec(Spec):
    """Delay between writing a torque command and the joints receiving it."""

    ticks_min: Annotated[int, Field(ge=0)] = Field(1, description="fewest control ticks")
    ticks_max: Annotated[int, Field(ge=0)] = Field(3, description="most control ticks")

    @model_validator(mode="after")
    def _ordered(self) -> LatencySpec:
        if self.ticks_min > self.ticks_max:
            raise ValueError("ticks_min must not exceed ticks_max")
        return self


class PushSpec(Spec):
    """A horizontal push at the torso link's centre of mass, in a random direction."""

    probability: Fraction = Field(1.0, description="share of trials with a push [-]")
    force: Interval = Field(_interval(50.0, 150.0), description="push force [N]")
    duration: Positive = Field(0.1, description="push duration [s]")
    window: Interval | None = Field(
        None,
        description="simulated time the push starts in [s]; default: from 1 s to the end "
        "of the behaviour's nominal timeline",
    )


class SlipSpec(Spec):
    """A low-friction patch where a swinging foot is planned to touch down."""

    probability: Fraction = Field(0.5, description="share of trials with a patch [-]")
    friction: Interval = Field(_interval(0.2, 0.4), description="patch friction coefficient [-]")
    size: tuple[Positive, Positive] = Field(
        (0.3, 0.2), description="patch extents along the landing surface's x and y [m]"
    )


class ContactLossSpec(Spec):
    """A point contact (hand, hip...) that disappears briefly while it is held."""

    probability: Fraction = Field(0.5, description="share of trials with a loss [-]")
    duration: Interval = Field(_interval(0.02, 0.1), description="time without the contact [s]")
    points: list[str] | None = Field(
        None, description="robot points that may lose contact; default: every point contact"
    )


class EventsSpec(Spec):
    """Things that happen during a trial."""

    push: PushSpec | None = Field(PushSpec(), description="push on the torso; null: none")
    slip: SlipSpec | None = Field(SlipSpec(), description="slippery touchdown; null: none")
    contact_loss: ContactLossSpec | None = Field(
        ContactLossSpec(), description="brief loss of a contact; null: none"
    )


class CampaignSpec(Spec):
    """A robustness campaign: the randomization of every trial. Null disables a section."""

    model: ModelErrorSpec | None = Field(ModelErrorSpec(), description="model errors")
    friction: FrictionSpec | None = Field(FrictionSpec(), description="contact friction")
    placement: PlacementSpec | None = Field(PlacementSpec(), description="environment placement")
    sensors: SensorErrorSpec | None = Field(SensorErrorSpec(), description="sensor noise, bias")
    latency: LatencySpec | None = Field(
        None,
        description="control latency; off by default (docs/campaign.md: one tick already "
        "breaks today's controller); `latency: {}` gives 1-3 ticks",
    )
    events: EventsSpec = Field(EventsSpec(), description="pushes, slips, contact losses")


# what `--only` names: the top-level sections and the events, one by one
SECTIONS = ("model", "friction", "placement", "sensors", "latency", "push", "slip",
            "contact_loss")
_EVENTS = ("push", "slip", "contact_loss")


class SectionError(ValueError):
    """`--only` named a section that does not exist or that the campaign has switched off."""


def only_sections(spec: CampaignSpec, keep: Sequence[str]) -> CampaignSpec:
    """The campaign with every section but `keep` switched off (null).

    Each section draws from its own random stream, so a trial keeps exactly the faults it
    had in the full campaign for the sections kept: which kind of error breaks a behaviour
    is read from the same seeds with one section at a time. Nothing to keep: `spec` as it is.
    """
    if not keep:
        return spec
    unknown = [name for name in keep if name not in SECTIONS]
    if unknown:
        near = closest(unknown[0], SECTIONS)
        hint = f"did you mean {near!r}? " if near else ""
        raise SectionError(f"unknown campaign section {unknown[0]!r}; {hint}one of "
                           f"{', '.join(SECTIONS)}")
    off = [name for name in keep
           if (getattr(spec.events, name) if name in _EVENTS else getattr(spec, name)) is None]
    if off:
        raise SectionError(
            f"campaign section {off[0]!r} is off in this campaign: set it in a campaign file "
            f"(e.g. `{off[0]}: {{}}` for its defaults) to keep it")
    events = spec.events.model_copy(
        update={name: None for name in _EVENTS if name not in keep})
    update: dict[str, object] = {name: None for name in SECTIONS
                                 if name not in _EVENTS and name not in keep}
    return spec.model_copy(update=dict(update, events=events))


def load_campaign(path: Path | None, loaded: LoadedTask,
                  only: Sequence[str] = ()) -> CampaignSpec:
    """Read a campaign file (None: the defaults) and check its names against the task's
    robot and environment; raise a `SpecError` naming file, line and field."""
    if path is None:
        return only_sections(CampaignSpec(), only)
    source = load_yaml(Path(path))
    spec = validate_source(CampaignSpec, source)
    bodies = {b.name for b in loaded.environment.bodies}
    ground = {GROUND_NAME} if loaded.environment.ground is not None else set()
    points = set(loaded.robot.points) | set(loaded.robot.hands)
    problems: list[Problem] = []

    def check(loc: tuple[str | int, ...], name: str, valid: set[str], what: str) -> None:
        if name not in valid:
            problems.append(source.problem(loc, f"unknown {what} '{name}'", closest(name, valid)))

    if spec.friction is not None:
        for i, name in enumerate(spec.friction.bodies or []):
            check(("friction", "bodies", i), name, bodies | ground, "environment body")
    if spec.placement is not None:
        for i, name in enumerate(spec.placement.bodies or []):
            check(("placement", "bodies", i), name, bodies, "environment body")
    loss = spec.events.contact_loss
    if loss is not None:
        for i, name in enumerate(loss.points or []):
            check(("events", "contact_loss", "points", i), name, points, "robot point")
    if problems:
        raise SpecError(problems)
    return only_sections(spec, only)
