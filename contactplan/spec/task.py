"""The task file: phases with contact modes, nominal poses, costs, transitions, controller.

Everything a contact-rich behaviour needs is declared here, with no robot- or scene-specific
keys: robot points and environment surfaces are referred to by the names their own files
give them. Defaults keep small files readable; every number has a unit-obvious name.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import Discriminator, Field, Tag, model_validator

from contactplan.spec.base import (
    Finite,
    Name,
    NonNegative,
    Positive,
    PositiveVec2,
    Spec,
    Vec2,
    Vec3,
)

PositiveInt = Annotated[int, Field(gt=0)]
Axis = Literal["x", "y", "z"]


# --- contacts -----------------------------------------------------------------------------


class RegionSampling(Spec):
    """Where to sample a contact location: a named environment region or an inline rectangle.

    The rectangle is in the surface's (u, v) coordinates. Locations are drawn from a 2-D Halton
    sequence, so the same region sampled in several phases yields the same locations and the
    pose-sequence search can keep a contact where it is.
    """

    name: str | None = Field(None, description="a region of the environment file")
    center: Vec2 | None = Field(None, description="rectangle centre (u, v) on the surface [m]")
    size: PositiveVec2 | None = Field(None, description="rectangle extents (u, v) [m]")
    samples: PositiveInt = Field(1, description="number of sampled locations")
    sampler: Literal["halton"] = Field("halton", description="low-discrepancy sequence used")
    skip: Annotated[int, Field(ge=0)] = Field(0, description="Halton points skipped first")
    scramble: bool = Field(False, description="scrambled Halton (deterministic for a seed)")
    seed: Annotated[int, Field(ge=0)] = Field(0, description="seed of the scrambling")

    @model_validator(mode="after")
    def _name_or_rectangle(self) -> RegionSampling:
        if self.name is None and self.size is None:
            raise ValueError("give either 'name' (an environment region) or 'size'")
        if self.name is not None and (self.size is not None or self.center is not None):
            raise ValueError("give either 'name' or 'center'/'size', not both")
        return self


class ContactSpec(Spec):
    """One contact of a mode: a robot point (or foot sole) on an environment surface."""

    point: str = Field(description="robot point, or foot name for a planar contact")
    surface: str = Field(description="environment surface, e.g. 'table.top'")
    kind: Literal["point", "planar"] = Field(
        "point", description="point: a 3-D point force; planar: a foot sole flat on the surface"
    )
    mu: Positive | None = Field(
        None, description="friction coefficient (box model); default: the surface's friction"
    )
    force_max: Positive = Field(
        3000.0, description="upper bound of the normal force at each force point [N] "
        "(a planar contact's force points are its sole corners)"
    )
    force_min: NonNegative = Field(
        0.0, description="lower bound of the normal force at each force point [N]"
    )
    at: Vec2 | None = Field(None, description="fixed location (u, v) on the surface [m]")
    anchor: str | None = Field(
        None, description="robot point whose location `at`/`region` fixes (planar contacts: "
        "e.g. the toe); default: the contact point itself, or the sole centre"
    )
    region: RegionSampling | None = Field(None, description="sampled locations")
    yaw: Finite | None = Field(
        None, description="planar only: sole x axis angle from the surface u axis [rad]"
    )
    yaw_tolerance: NonNegative | None = Field(
        None, description="planar only: allowed yaw deviation [rad]; None: yaw is free"
    )

    @model_validator(mode="after")
    def _one_location(self) -> ContactSpec:
        if self.at is not None and self.region is not None:
            raise ValueError("give either 'at' or 'region', not both")
        if self.force_min > self.force_max:
            raise ValueError("force_min must not exceed force_max")
        if self.kind == "point" and self.yaw is not None:
            raise ValueError("'yaw' applies to planar contacts only")
        return self


# --- nominal poses ------------------------------------------------------------------------


class BasePoseSpec(Spec):
    """Floating-base pose: position [m] and roll-pitch-yaw [rad] of the base link."""

    position: Vec3 = Field(description="base link origin in the world [m]")
    rpy: Vec3 = Field((0.0, 0.0, 0.0), description="base roll, pitch, yaw (URDF convention) [rad]")


class NominalPoseSpec(Spec):
    """A starting point of the pose optimization and the pose its shape cost pulls towards."""

    name: Name | None = Field(None, description="a label for people; not referred to")
    base: BasePoseSpec | None = Field(
        None, description="base pose; default: that of `like` or of the previous phase"
    )
    joints: dict[str, Finite] = Field(
        default_factory=dict,
        description="joint angles [rad]; unspecified joints keep the values of `like` or of "
        "the previous phase's first nominal pose (0 in the first phase)",
    )
    like: str | None = Field(
        None, description="start from another phase's first nominal pose, then apply these"
    )


# --- costs --------------------------------------------------------------------------------


class HingeCostSpec(Spec):
    """Geometry cost r(x) = 0 for x >= 0, x^2 for x < 0 on a robot point's world coordinate."""

    point: str = Field(description="robot point whose world coordinate is bounded")
    axis: Axis = Field(description="world axis of the coordinate")
    min: Finite | None = Field(None, description="keep the coordinate above this [m]")
    max: Finite | None = Field(None, description="keep the coordinate below this [m]")
    weight: NonNegative = Field(100.0, description="weight of the squared excess [1/m^2]")

    @model_validator(mode="after")
    def _a_bound(self) -> HingeCostSpec:
        if self.min is None and self.max is None:
            raise ValueError("give 'min' or 'max'")
        return self


class CollisionCostSpec(Spec):
    """Hinge on the signed distance between robot collision spheres and environment bodies."""

    weight: NonNegative = Field(1000.0, description="weight of the squared distance deficit")
    margin: NonNegative = Field(0.01, description="distance below which the cost starts [m]")


class JointLimitMarginSpec(Spec):
    """Hinge on joint angles near their limits: a pose with a joint on its limit leaves the
    controller no authority along it, and the real joint, pressed on its stop, carries load
    the plan gives the motor."""

    margin: Positive = Field(description="distance from each limit where the cost starts "
                             "[rad, or m for prismatic joints]")
    weight: NonNegative = Field(100.0, description="weight of the squared intrusion")


class CostsSpec(Spec):
    """Pose cost C_p: shape, geometry and force terms with their weights."""

    orientation: dict[str, NonNegative] = Field(
        default_factory=dict,
        description="link or point -> weight on its orientation error to the nominal pose",
    )
    nominal: NonNegative = Field(1.0, description="weight on joint deviation from the nominal")
    contact_force: dict[str, NonNegative] = Field(
        default_factory=dict, description="contact point -> weight on its squared force [1/N^2]"
    )
    keep_out: list[HingeCostSpec] = Field(
        default_factory=list, description="hinge costs r(x) on robot point coordinates"
    )
    collision: CollisionCostSpec | None = Field(
        CollisionCostSpec(), description="robot-environment collision cost; null: none"
    )
    joint_limit_margin: JointLimitMarginSpec | None = Field(
        None, description="hinge cost on every actuated joint within `margin` of a limit; "
        "null: none (the limits stay hard constraints either way)"
    )


class TorqueLimitPolicySpec(Spec):
    """What to do when the best force distribution still exceeds a torque limit."""

    raise_: dict[str, Positive] = Field(
        default_factory=dict,
        alias="raise",
        description="cost path (e.g. 'orientation.<link>' or 'nominal') -> factor",
    )
    attempts: Annotated[int, Field(ge=0)] = Field(
        2, description="re-optimizations at most; attempt k multiplies the weights by factor^k"
    )


# --- phases -------------------------------------------------------------------------------


class PhaseSpec(Spec):
    """A stage of the behaviour with a fixed contact mode."""

    name: Name = Field(description="phase name, used by transitions, `like` and the logs")
    contacts: list[ContactSpec] = Field(
        min_length=1, description="the contact mode: every contact held during the phase"
    )
    nominal: list[NominalPoseSpec] = Field(
        min_length=1, description="nominal poses; each is a separate start of every sample"
    )
    costs: CostsSpec = Field(CostsSpec(), description="pose cost C_p of the phase's poses")
    on_torque_limit: TorqueLimitPolicySpec = Field(
        TorqueLimitPolicySpec(), description="re-optimization when a torque limit is exceeded"
    )
    hold: NonNegative = Field(1.0, description="time to hold the phase's pose on arrival [s]")


# --- transitions --------------------------------------------------------------------------


class SwingMotion(Spec):
    """Lift a foot (or hand) off its contact and put it on the next phase's location."""

    swing: str = Field(description="foot or robot point that moves")
    clearance: NonNegative = Field(0.08, description="apex height above the straight path [m]")
    lift: NonNegative = Field(0.03, description="initial lift along the surface normal [m]")
    duration: Positive = Field(3.0, description="swing time, lift-off to planned touchdown [s]")
    touchdown: Literal["soft", "hard"] = Field(
        "hard", description="soft: toe up, heel first, compliant ankle; hard: sole flat"
    )
    toe_up: NonNegative = Field(0.1, description="soft touchdown: toe-up tilt [rad]")
    orientation_weight: Annotated[float, Field(ge=0.0, le=1.0)] = Field(
        1.0,
        description="share of the foot task's weight the sole's orientation gets while it "
        "swings (the QP weighs position [m] and orientation [rad] alike otherwise): below 1 "
        "the leg may turn the sole on the way to stay on the arc (a seated leg at its "
        "hip-roll limit cannot hold both); from touchdown on the sole gets its full weight",
    )


class RotateFootMotion(Spec):
    """Rotate a loaded foot on its toe: toe down (heel up), yaw, toe up (heel down)."""

    rotate_foot: str = Field(description="foot that turns (in contact in both phases)")
    heel_lift: NonNegative = Field(0.05, description="heel lift at the toe-down step [m]")
    duration: Positive = Field(3.0, description="time of the three steps together [s]")


class ReleaseMotion(Spec):
    """Remove a contact: unload it, then move the point away along the surface normal."""

    release: str = Field(description="contact point that leaves (in contact in `from`)")
    retreat: NonNegative = Field(0.05, description="distance moved off the surface [m]")
    duration: Positive = Field(2.0, description="time to move off the surface [s]")


class MoveMotion(Spec):
    """Move the whole body to the next phase's planned pose (smooth interpolation)."""

    move: Literal["pose"] = Field("pose", description="whole-body move to the next phase's pose")
    duration: Positive = Field(3.0, description="time of the move [s]")


MOTION_KEYS = ("swing", "rotate_foot", "release", "move")


MOTION_MODELS = (SwingMotion, RotateFootMotion, ReleaseMotion, MoveMotion)


def _motion_kind(value: object) -> str | None:
    """Pick the motion model by its leading key, so errors name the right fields."""
    if isinstance(value, dict):
        return next((key for key in MOTION_KEYS if key in value), None)
    for key, cls in zip(MOTION_KEYS, MOTION_MODELS, strict=True):
        if isinstance(value, cls):
            return key
    return None


Motion = Annotated[
    Annotated[SwingMotion, Tag("swing")]
    | Annotated[RotateFootMotion, Tag("rotate_foot")]
    | Annotated[ReleaseMotion, Tag("release")]
    | Annotated[MoveMotion, Tag("move")],
    Discriminator(
        _motion_kind,
        custom_error_type="motion_kind",
        custom_error_message="a motion needs one of the keys: swing, rotate_foot, release, move",
    ),
]


class DoneWhenSpec(Spec):
    """Completion conditions of a transition, all of which must hold (after its motions)."""

    force_above: dict[str, NonNegative] = Field(
        default_factory=dict, description="foot -> minimum upward force it must carry [N]"
    )
    tracking_error_below: Positive = Field(
        0.05, description="pelvis tracking error to the phase pose [m]"
    )
    settle: NonNegative = Field(0.5, description="time the conditions must hold [s]")


class AbortSpec(Spec):
    """Abnormal situations that stop the behaviour in a safe hold (checked every tick)."""

    tracking_error_above: Positive = Field(0.15, description="pelvis tracking error [m]")
    tilt_above: Positive = Field(0.6, description="pelvis tilt from vertical [rad]")
    support_lost_below: NonNegative | None = Field(
        0.02, description="a supporting foot the feed-forward's force distribution loads with "
        "at least `support_expected` of the weight, measured below this share of the weight "
        "for `support_lost_for` seconds, has lost its contact [-]; null: not checked")
    support_expected: Positive = Field(
        0.15, description="share of the weight above which a supporting foot must carry [-]")
    support_lost_for: Positive = Field(0.5, description="how long a lost contact is tolerated [s]")
    support_feet_share: Annotated[float, Field(ge=0.0, le=1.0)] = Field(
        0.5, description="a lost foot contact counts only while the feed-forward puts at least "
        "this share of the weight on the feet together (the paper's threshold for the feet "
        "carrying the body): seated on a hip that carries most of it, a foot lifted by the "
        "other leg's push is not a lost support [-]")


class TransitionSpec(Spec):
    """How to get from one phase's pose to the next's."""

    from_: str = Field(alias="from", description="phase the transition leaves")
    to: str = Field(description="phase it reaches (the one right after `from`)")
    motions: list[Motion] = Field(
        default_factory=lambda: [MoveMotion()], description="motions, run one after the other"
    )
    shift: Positive = Field(
        2.0, description="time to move onto the planned support pose before a contact lifts [s]"
    )
    support_tolerance: Positive = Field(
        0.06, description="pelvis tracking error under which the body counts as on its support "
        "pose; the contacts wait to lift until then [m]"
    )
    final_move: Positive = Field(
        2.5, description="time to move from the support pose to the next phase's pose [s] "
        "(when no 'move' motion is given)"
    )
    done_when: DoneWhenSpec = Field(
        DoneWhenSpec(), description="conditions for entering `to`, checked after the motions"
    )
    timeout: Positive = Field(30.0, description="time after which the transition aborts [s]")
    on_abort: Literal["hold"] = Field("hold", description="after a timeout: hold the pose")


# --- controller ---------------------------------------------------------------------------


class TaskGainSpec(Spec):
    """Weight and PD gains of one task of the online pose optimization (Eq. 6)."""

    weight: NonNegative = Field(description="task weight w_i")
    kp: NonNegative = Field(description="position error gain [1/s]")
    kd: NonNegative = Field(description="velocity error gain [-]")


class ControllerTasksSpec(Spec):
    """The paper's Table I."""

    joints: TaskGainSpec = Field(
        TaskGainSpec(weight=0.05, kp=2.0, kd=0.9), description="joint angles to the reference"
    )
    pelvis_position: TaskGainSpec = Field(
        TaskGainSpec(weight=0.05, kp=4.0, kd=0.9), description="pelvis position"
    )
    foot_position: TaskGainSpec = Field(
        TaskGainSpec(weight=500.0, kp=4.0, kd=0.9),
        description="feet (planar contacts): position and orientation",
    )
    hand_position: TaskGainSpec = Field(
        TaskGainSpec(weight=50.0, kp=4.0, kd=0.9),
        description="every point contact (hands, wrists, pelvis on a seat...): position",
    )
    com_position: TaskGainSpec = Field(
        TaskGainSpec(weight=5.0, kp=2.0, kd=0.9), description="centre of mass position"
    )
    torso_orientation: TaskGainSpec = Field(
        TaskGainSpec(weight=500.0, kp=2.0, kd=0.0), description="torso link orientation"
    )
    pelvis_orientation: TaskGainSpec = Field(
        TaskGainSpec(weight=0.0, kp=10.0, kd=0.0),
        description="the QP model's pelvis orientation towards the IMU's, or towards the "
        "plan's (`controller.pelvis_orientation_target`; not in Table I; weight 0: off). The "
        "model integrates its own floating base and nothing else ties its orientation to the "
        "real one: a seated model rolls its pelvis to reach where the real pelvis, on its "
        "seat, cannot, and the real foot then misses by centimetres",
    )


class EstimatorSpec(Spec):
    """Pelvis position/velocity estimator (steady-state multiple-model Kalman filter)."""

    reference_force_fraction: Positive = Field(
        0.5, description="feet carry less than this share of the weight: pelvis is reference"
    )
    process_noise: Positive = Field(
        1.0, description="pelvis acceleration noise, white and held over each tick [m/s^2]"
    )
    measurement_noise: Positive = Field(0.002, description="reference-point position noise [m]")
    stationary_velocity_noise: Positive = Field(
        0.01, description="pelvis reference: noise of its zero-velocity pseudo-measurement [m/s]"
    )
    reference_hysteresis: NonNegative = Field(
        0.05,
        description="share of the weight by which forces must cross a switching threshold "
        "before the reference point changes (0: the paper's heuristic exactly)",
    )
    slip_ratio: Positive | None = Field(
        None,
        description="a foot whose horizontal force exceeds this share of its vertical force "
        "(world frame) is taken to slide and is not used as a reference point; null: never "
        "(the paper's rule). Set it a little below the friction coefficient of the surfaces "
        "the feet stand on",
    )
    max_coast: NonNegative = Field(
        0.0,
        description="with slip_ratio set, while every loaded foot slides the estimate runs on "
        "the IMU alone for at most this long [s], then takes the paper's choice again (0: "
        "never; an accelerometer bias drifts the estimate, and the drift stays)",
    )
    foot_point: Literal["toe", "center_of_pressure"] = Field(
        "toe",
        description="which point of the reference foot is taken as fixed: the toe (the "
        "paper's), or the foot's centre of pressure from its force/torque sensor, which stays "
        "on the ground when the foot rolls onto its heel or an edge",
    )


class AvoidanceSpec(Spec):
    """Online collision avoidance: the QP pushes the links whose collision spheres come closer
    than `margin` to an environment body away from it (the controller's own model of the
    world, at the estimated pelvis: the planned path may graze an obstacle and the body lags
    it by centimetres)."""

    margin: Positive = Field(0.03, description="distance below which a link is pushed away [m]")
    weight: Positive = Field(500.0, description="weight of each push task (cf. Table I)")
    gain: Positive = Field(10.0, description="rate at which a missing distance is recovered [1/s]")
    period: Annotated[int, Field(ge=1)] = Field(
        10, description="control ticks between two distance queries (the pushes are held)"
    )
    obstacles_only: bool = Field(
        True, description="push away from bodies marked `obstacle: true` only; false: from "
        "every body except where a contact of the current motion touches it"
    )


class LoadBalanceSpec(Spec):
    """The feet's measured centre of pressure fed back on the CoM target
    (control/balance.py): while the feet alone carry the body, the CoM target moves until the
    centre of pressure of their measured forces is the planned one; a swing waits until its
    foot is unloaded for real."""

    gain: Positive = Field(0.5, description="rate at which the centre-of-pressure error moves "
                           "the CoM target [1/s]")
    limit: Positive = Field(0.05, description="largest offset of the CoM target [m]")
    min_load: Annotated[float, Field(ge=0.0, le=1.0)] = Field(
        0.5, description="share of the weight the feet must carry for their centre of "
        "pressure to count")
    lift_below: Annotated[float, Field(ge=0.0, le=1.0)] = Field(
        0.05, description="a foot lifts for its swing only once it carries less than this "
        "share of the weight (the transition's clock waits at the end of its shift, up to the "
        "transition's timeout)")


class ControllerSpec(Spec):
    """Online controller settings."""

    dt: Positive = Field(0.001, description="control period [s]")
    regularization: NonNegative = Field(0.005, description="w_d on ||B qdot||^2")
    tasks: ControllerTasksSpec = Field(
        ControllerTasksSpec(), description="weights and gains of the QP tasks (Table I)"
    )
    estimator: EstimatorSpec = Field(EstimatorSpec(), description="pelvis state estimator")
    settle: NonNegative = Field(1.0, description="settling time before the first phase [s]")
    com_feedback: Literal["model", "estimate"] = Field(
        "model",
        description="model: the CoM task tracks the internal model's CoM; estimate: the model's "
        "CoM shifted by the estimated pelvis's offset from the model's pelvis, so the CoM task "
        "(not only the light pelvis task) corrects where the body really is",
    )
    avoid_collisions: AvoidanceSpec | None = Field(
        None, description="online collision avoidance against the environment; null: off"
    )
    pelvis_orientation_target: Literal["imu", "plan"] = Field(
        "imu",
        description="what the `pelvis_orientation` task turns the model's pelvis towards. imu: "
        "the measured orientation (the model follows the real pelvis; nothing tracks the "
        "plan's pelvis orientation, so a standing body may stay tenths of a radian off it, "
        "its legs and back making up the difference). plan: the planned orientation, the "
        "error measured with the IMU (as the torso task does), whenever no support contact "
        "is on the pelvis link; while one is (a hip on a seat, where the planned orientation "
        "may be out of reach), the IMU's",
    )
    velocity_feedforward: bool = Field(
        False,
        description="add a moving point's reference velocity to its task (swings, approaches): "
        "Eq. 6's PD alone lags a target moving at v by v / kp (7 cm at a 3 s seated swing's "
        "peak speed with Table I's kp = 4), so the foot comes down short of where it is aimed; "
        "false: Eq. 6 exactly. Supporting contacts never get it",
    )
    load_balance: LoadBalanceSpec | None = Field(
        None, description="CoM target corrected by the feet's measured centre of pressure; "
        "null: off (the paper's controller)"
    )
    base_feedback: Literal["tasks", "reset"] = Field(
        "tasks",
        description="tasks: the QP's model integrates its own floating base (Eq. 7) and the "
        "estimated pelvis and IMU orientation close the loop through the pelvis and torso "
        "tasks; reset: the model's base is overwritten by the estimate every tick",
    )


class ConnectivitySpec(Spec):
    """Pose-sequence cost C_c = w1 sum ||p_i(q) - p_i(q')||^2 + w2 ||B(q - q')||^2."""

    contact_weight: NonNegative = Field(1.0e4, description="w1")
    joint_weight: NonNegative = Field(1.0e1, description="w2")
    points: list[str] | None = Field(
        None, description="robot points p_i; default: every contact point of either phase"
    )
    kept_contact_tolerance: Positive | None = Field(
        0.03,
        description="a planar contact (foot) kept through a transition (in both phases, not "
        "swung, released or rotated) may not move any sole corner more than this between the two "
        "poses [m]: "
        "such pairs are not connected, since a loaded foot does not slide; null: no such rule",
    )
    swing_reach_weight: NonNegative = Field(
        0.0, description="penalty per m^2 by which a swing's limb misses its arc by more than "
        "1 cm (the plan's swing check, the body held where the swing starts), added to the "
        "edges the sequence search uses, checked lazily like the moves' collisions: the "
        "search then prefers landings the swinging leg reaches (0: swings are only checked "
        "on the chosen sequence, and warned about)",
    )


class PlannerSpec(Spec):
    """Offline pose optimization settings."""

    max_iterations: PositiveInt = Field(100, description="QP iterations per pose")
    contact_tolerance: Positive = Field(0.001, description="contact error accepted [m]")
    equilibrium_tolerance: Positive = Field(1.0, description="base residual accepted [N, N m]")
    warm_start: bool = Field(
        True, description="solve the first candidate of each phase and nominal pose from the "
        "nominal pose and the others from its solution (false: every one from the nominal "
        "pose, slower; may find other local optima)",
    )
    exact_hinges: bool = Field(
        True, description="hinge costs (keep-out, joint margin, collision) exact in each QP "
        "(false: Gauss-Newton rows on the active ones, which make the steps cycle and stop at "
        "the trust-region floor, unconverged)",
    )
    cost_tolerance: NonNegative = Field(
        1e-6, description="stop a pose's QP iterations once the costs at the last four "
        "iterates agree within this share, with the contacts held (0: only when the step "
        "vanishes)",
    )


class SuccessSpec(Spec):
    """What must hold at the end of the behaviour (and, for obstacles, all through it)."""

    final_contacts: dict[str, str] = Field(
        default_factory=dict, description="foot or point -> surface it must rest on at the end"
    )
    only_final_contacts: bool = Field(True, description="no other robot link touches anything")
    pelvis_height_min: Finite | None = Field(
        None, description="pelvis origin height above the mean sole height [m]"
    )
    tilt_max: Positive = Field(0.3, description="pelvis tilt from vertical [rad]")
    pelvis_tracking_rms_max: Positive = Field(0.05, description="RMS pelvis tracking error [m]")
    obstacle_force_max: NonNegative | None = Field(
        None, description="largest normal force [N] with which any robot link may press on an "
        "obstacle (a body the environment marks `obstacle: true`) at any time of the run; "
        "null: not judged (the run's summary lists the obstacles touched either way)")


class ViewSpec(Spec):
    """Camera for the pictures of plans and runs, aimed at the robot's pelvis."""

    yaw: Finite = Field(125.0, description="camera yaw about world z [deg]")
    pitch: Finite = Field(-18.0, description="camera pitch, negative looks down [deg]")
    distance: Positive = Field(2.6, description="distance from the pelvis [m]")


class TaskSpec(Spec):
    """A contact-rich behaviour."""

    name: Name = Field(description="task name, written into plans and logs")
    description: str = Field("", description="free text for people")
    robot: str = Field(description="robot file, relative to this file")
    environment: str = Field(description="environment file, relative to this file")
    phases: list[PhaseSpec] = Field(min_length=1, description="the stages, in order")
    transitions: list[TransitionSpec] = Field(
        default_factory=list,
        description="from each phase to the next; a phase without one gets a plain move",
    )
    connectivity: ConnectivitySpec = Field(
        ConnectivitySpec(), description="pose-sequence cost C_c between consecutive poses"
    )
    planner: PlannerSpec = Field(PlannerSpec(), description="offline pose optimization")
    controller: ControllerSpec = Field(ControllerSpec(), description="online controller")
    success: SuccessSpec = Field(SuccessSpec(), description="what must hold at the end")
    abort: AbortSpec = Field(AbortSpec(), description="when to stop in a safe hold")
    view: ViewSpec = ViewSpec()
