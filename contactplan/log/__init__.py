"""run.mcap: JSON messages with JSON Schemas, stamped with simulated time, crash-safe.

Write with `RunLogger`, read (finished or interrupted files) with `read_messages`, check with
`inspect_log`, make an interrupted file whole with `repair`. Topics are listed in
`docs/log-topics.md`; their schemas live in `contactplan.log.schemas`.
"""

from contactplan.log.reader import (
    LogFormatError,
    LoggedAttachment,
    LoggedMessage,
    LogInfo,
    LogPass,
    inspect_log,
    read_attachments,
    read_messages,
    read_metadata,
    repair,
)
from contactplan.log.schemas import TOPICS, TopicSchema, schema_for
from contactplan.log.writer import (
    LOG_FORMAT,
    RunLogger,
    foxglove_time,
    log_message,
    tf_message,
    to_nanoseconds,
)

__all__ = [
    "LOG_FORMAT",
    "TOPICS",
    "LogFormatError",
    "LogInfo",
    "LogPass",
    "LoggedAttachment",
    "LoggedMessage",
    "RunLogger",
    "TopicSchema",
    "foxglove_time",
    "inspect_log",
    "log_message",
    "read_attachments",
    "read_messages",
    "read_metadata",
    "repair",
    "schema_for",
    "tf_message",
    "to_nanoseconds",
]
