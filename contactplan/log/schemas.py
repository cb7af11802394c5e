"""JSON Schemas of the run.mcap topics, and the registry topic -> schema.

The schemas are the file's contract: a tool reading `run.mcap` can rely on these fields. They
are also read by Foxglove, whose JSON Schema parser accepts a narrow dialect: every object node
needs `"type": "object"` and a `properties` map, every `type` is a single string, every array
has typed `items`, and enumerated integers are `oneOf` of `{title, const}`. Keywords such as
`minItems`, `enum` or `additionalProperties` are ignored by Foxglove but used by validators.

`foxglove.*` schemas follow Foxglove's documented message definitions (written here, not copied)
so its 3D and Log panels recognise them by name.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
SCHEMA_ENCODING = "jsonschema"  # MCAP well-known schema encoding
MESSAGE_ENCODING = "json"  # MCAP well-known message encoding

Schema = dict[str, Any]


@dataclass(frozen=True)
class TopicSchema:
    """A schema as registered in the MCAP file: `name` is what Foxglove matches on."""

    name: str
    schema: Schema


def _number(description: str) -> Schema:
    return {"type": "number", "description": description}


def _string(description: str) -> Schema:
    return {"type": "string", "description": description}


def _vector(size: int, description: str) -> Schema:
    return {
        "type": "array",
        "items": {"type": "number"},
        "minItems": size,
        "maxItems": size,
        "description": description,
    }


def _numbers(description: str) -> Schema:
    return {"type": "array", "items": {"type": "number"}, "description": description}


def _object(
    title: str, description: str, properties: dict[str, Schema], optional: tuple[str, ...] = ()
) -> Schema:
    """A closed object: every property required unless listed in `optional`."""
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": [name for name in properties if name not in optional],
        "additionalProperties": False,
    }


def _root(schema: Schema) -> Schema:
    return {"$schema": JSON_SCHEMA_DIALECT, **schema}


# --- Foxglove well-known schemas --------------------------------------------------------------

_TIME = {
    "title": "time",
    "description": "Timestamp: simulated time since the start of the run",
    "type": "object",
    "properties": {
        "sec": {"type": "integer", "minimum": 0, "description": "whole seconds"},
        "nsec": {
            "type": "integer",
            "minimum": 0,
            "maximum": 999_999_999,
            "description": "nanoseconds past `sec`",
        },
    },
    "required": ["sec", "nsec"],
    "additionalProperties": False,
}


def _xyz(title: str, description: str, axes: str) -> Schema:
    return _object(title, description, {a: {"type": "number"} for a in axes})


FRAME_TRANSFORMS = TopicSchema(
    "foxglove.FrameTransforms",
    _root(
        _object(
            "foxglove.FrameTransforms",
            "An array of FrameTransform messages",
            {
                "transforms": {
                    "type": "array",
                    "description": "Array of transforms",
                    "items": _object(
                        "foxglove.FrameTransform",
                        "Pose of `child_frame_id` in `parent_frame_id`",
                        {
                            "timestamp": _TIME,
                            "parent_frame_id": _string("Name of the parent frame"),
                            "child_frame_id": _string("Name of the child frame"),
                            "translation": _xyz(
                                "foxglove.Vector3",
                                "Child origin in the parent frame [m]",
                                "xyz",
                            ),
                            "rotation": _xyz(
                                "foxglove.Quaternion",
                                "Child orientation in the parent frame (unit quaternion)",
                                "xyzw",
                            ),
                        },
                    ),
                }
            },
        )
    ),
)

LOG_LEVELS = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}

LOG = TopicSchema(
    "foxglove.Log",
    _root(
        _object(
            "foxglove.Log",
            "A log message",
            {
                "timestamp": _TIME,
                "level": {
                    "description": "Log level",
                    "oneOf": [{"title": k, "const": v} for k, v in LOG_LEVELS.items()],
                },
                "message": _string("Log message"),
                "name": _string("Process or node name"),
                "file": _string("Filename"),
                "line": {"type": "integer", "minimum": 0, "description": "Line number"},
            },
        )
    ),
)

# --- contactplan schemas ----------------------------------------------------------------------

BASE_STATE = TopicSchema(
    "contactplan.BaseState",
    _root(
        _object(
            "contactplan.BaseState",
            "Emulator ground truth of the floating base (pelvis), world frame",
            {
                "position": _vector(3, "base origin [m]"),
                "orientation": _vector(4, "base orientation, quaternion [qx, qy, qz, qw]"),
                "linear_velocity": _vector(3, "base origin velocity [m/s]"),
                "angular_velocity": _vector(3, "base angular velocity, world frame [rad/s]"),
            },
            optional=("angular_velocity",),
        )
    ),
)

BASE_ESTIMATE = TopicSchema(
    "contactplan.BaseEstimate",
    _root(
        _object(
            "contactplan.BaseEstimate",
            "State estimator's floating base, world frame",
            {
                "position": _vector(3, "estimated base origin [m]"),
                "linear_velocity": _vector(3, "estimated base velocity [m/s]"),
                "reference_point": _vector(
                    3, "contact point the estimate is anchored to (e.g. a stance foot) [m]"
                ),
                "reference_name": _string(
                    "which reference point: a foot name from robot.yaml, or the base link"
                ),
                "orientation": _vector(4, "estimated orientation, quaternion [qx, qy, qz, qw]"),
            },
            optional=("orientation", "reference_name"),
        )
    ),
)

BASE_DESIRED = TopicSchema(
    "contactplan.BaseDesired",
    _root(
        _object(
            "contactplan.BaseDesired",
            "Controller's desired floating base, world frame",
            {
                "position": _vector(3, "desired base origin [m]"),
                "orientation": _vector(4, "desired orientation, quaternion [qx, qy, qz, qw]"),
                "linear_velocity": _vector(3, "desired base velocity [m/s]"),
            },
            optional=("orientation", "linear_velocity"),
        )
    ),
)


def _joint_schema(name: str, description: str, kind: str) -> TopicSchema:
    return TopicSchema(
        name,
        _root(
            _object(
                name,
                description + "; the four arrays have the same length and order",
                {
                    "name": {
                        "type": "array",
                        "items": {"type": "string"},
                        "description": "joint names",
                    },
                    "position": _numbers(f"{kind} joint positions [rad or m]"),
                    "velocity": _numbers(f"{kind} joint velocities [rad/s or m/s]"),
                    "effort": _numbers(f"{kind} joint torques [N m] (forces [N] if prismatic)"),
                },
            )
        ),
    )


JOINT_STATE = _joint_schema("contactplan.JointState", "Measured joint state", "measured")
JOINT_COMMAND = _joint_schema("contactplan.JointCommand", "Joint command sent", "commanded")

CONTACTS = TopicSchema(
    "contactplan.Contacts",
    _root(
        _object(
            "contactplan.Contacts",
            "Emulator ground-truth contacts of the robot, one entry per touching link",
            {
                "contacts": {
                    "type": "array",
                    "description": "touching robot links",
                    "items": _object(
                        "contactplan.Contact",
                        "One robot link touching one environment body",
                        {
                            "link": _string("robot link"),
                            "body": _string("environment body (or surface) touched"),
                            "normal_force": _number("total normal force on the link [N]"),
                            "position": _vector(3, "mean contact point, world frame [m]"),
                            "points": {"type": "integer", "description": "contact points"},
                        },
                        optional=("position", "points"),
                    ),
                }
            },
        )
    ),
)

POINT_TARGETS = TopicSchema(
    "contactplan.PointTargets",
    _root(
        _object(
            "contactplan.PointTargets",
            "What the online QP tracks and where its internal model is: each reference point's "
            "target and the model's position of that point, with the model's floating base "
            "(the model integrates its own base, so it can drift from the real one)",
            {
                "model_base": _object(
                    "contactplan.ModelBase",
                    "The QP model's floating base (world frame)",
                    {
                        "position": _vector(3, "model pelvis origin [m]"),
                        "orientation": _vector(4, "model pelvis quaternion [qx, qy, qz, qw]"),
                    },
                ),
                "points": {
                    "type": "array",
                    "description": "every point the QP tracks this tick (contacts, swings)",
                    "items": _object(
                        "contactplan.PointTarget",
                        "One tracked robot point",
                        {
                            "name": _string("robot frame"),
                            "position": _vector(3, "reference position, world frame [m]"),
                            "velocity": _vector(3, "reference velocity [m/s]"),
                            "model_position": _vector(
                                3, "the point in the QP's model after this tick [m]"),
                            "support": {"type": "boolean",
                                        "description": "a hard (supporting) contact this tick"},
                        },
                    ),
                },
            },
        )
    ),
)

FOOT_FT = TopicSchema(
    "contactplan.FootForceTorque",
    _root(
        _object(
            "contactplan.FootForceTorque",
            "Foot force/torque sensors: wrench the environment applies to each foot",
            {
                "sensors": {
                    "type": "array",
                    "description": "one entry per foot sensor",
                    "items": _object(
                        "contactplan.ForceTorque",
                        "One force/torque sensor",
                        {
                            "name": _string("foot (sensor) name from robot.yaml"),
                            "upward_force": _number(
                                "force along the sole normal (sensor z), positive pushing up [N]"
                            ),
                            "force": _vector(3, "force in the sensor frame [N]"),
                            "torque": _vector(3, "torque in the sensor frame [N m]"),
                            "frame": _string("sensor frame"),
                        },
                        optional=("force", "torque", "frame"),
                    ),
                }
            },
        )
    ),
)

IMU = TopicSchema(
    "contactplan.Imu",
    _root(
        _object(
            "contactplan.Imu",
            "Pelvis IMU as the controller read it (noise and bias included)",
            {
                "orientation": _vector(4, "pelvis orientation in the world, [qx, qy, qz, qw]"),
                "angular_velocity": _vector(3, "angular velocity, pelvis frame [rad/s]"),
                "linear_acceleration": _vector(
                    3, "proper acceleration (gravity included), pelvis frame [m/s^2]"
                ),
            },
        )
    ),
)

PHASE_EVENTS = ("enter", "exit", "abort")

PHASE = TopicSchema(
    "contactplan.PhaseEvent",
    _root(
        _object(
            "contactplan.PhaseEvent",
            "A phase state-machine event",
            {
                "phase": _string("phase name from the task file"),
                "event": {
                    "type": "string",
                    "enum": list(PHASE_EVENTS),
                    "description": "enter, exit or abort",
                },
                "reason": _string("why (e.g. the done_when condition met); may be empty"),
            },
        )
    ),
)

RUN_SUMMARY = TopicSchema(
    "contactplan.RunSummary",
    _root(
        _object(
            "contactplan.RunSummary",
            "Outcome of the run, logged once at the end",
            {
                "success": {"type": "boolean", "description": "behaviour succeeded"},
                "reason": _string("why it succeeded or failed"),
                "sim_time_s": _number("simulated duration [s]"),
                "wall_time_s": _number("wall-clock duration [s]"),
                "real_time_factor": _number("sim_time_s / wall_time_s"),
            },
        )
    ),
)

GENERIC = TopicSchema(
    "contactplan.Unregistered",
    # `properties` is empty rather than absent: Foxglove's parser requires the key.
    {"$schema": JSON_SCHEMA_DIALECT, "type": "object", "properties": {}},
)

TOPICS: dict[str, TopicSchema] = {
    "/truth/base": BASE_STATE,
    "/estimate/base": BASE_ESTIMATE,
    "/desired/base": BASE_DESIRED,
    "/desired/points": POINT_TARGETS,
    "/joint_states": JOINT_STATE,
    "/joint_commands": JOINT_COMMAND,
    "/contacts/truth": CONTACTS,
    "/sensors/foot_ft": FOOT_FT,
    "/sensors/imu": IMU,
    "/phase": PHASE,
    "/log": LOG,
    "/tf": FRAME_TRANSFORMS,
    "/run/summary": RUN_SUMMARY,
}


def schema_for(topic: str) -> TopicSchema:
    """The registered schema of `topic`, or the generic object schema for other topics."""
    return TOPICS.get(topic, GENERIC)
