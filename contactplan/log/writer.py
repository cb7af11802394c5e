"""`RunLogger`: writes run.mcap, JSON messages stamped with simulated time, crash-safe.

Crash safety has three layers:
- every `flush_period_s` of simulated time the open chunk is closed and handed to the OS, so a
  killed process (SIGKILL, segfault in the physics engine) loses at most the last period;
  `contactplan.log.reader` recovers every complete chunk of such an unfinished file;
- `finish()` (run by the context manager on normal exit and on any exception, including the
  KeyboardInterrupt of Ctrl-C) writes the summary and indexes;
- inside the context manager a Ctrl-C arriving while a record is half-written is held back until
  the record is complete, so the file `finish()` writes is never corrupt.

Messages are expected in non-decreasing simulated time (a control loop's order); the reader
returns them in log-time order under that condition.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterable, Mapping, Sequence
from types import FrameType, TracebackType
from typing import Any

import numpy as np
import orjson
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from contactplan import __version__
from contactplan.log.schemas import (
    LOG_LEVELS,
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    schema_for,
)

LOG_FORMAT = "contactplan.run/1"
FORMAT_METADATA = "contactplan"  # name of the metadata record that identifies the file

_COMPRESSION = {
    "zstd": CompressionType.ZSTD,
    "lz4": CompressionType.LZ4,
    "none": CompressionType.NONE,
}

Frame = tuple[str, str, Sequence[float], Sequence[float]]  # parent, child, xyz, quat xyzw


def to_nanoseconds(sim_time_s: float) -> int:
    """MCAP log time of a simulated time [s]."""
    t_ns = round(sim_time_s * 1e9)
    if t_ns < 0:
        raise ValueError(f"simulated time must be >= 0, got {sim_time_s}")
    return t_ns


def foxglove_time(sim_time_s: float) -> dict[str, int]:
    """Foxglove `time` ({sec, nsec}) of a simulated time [s]."""
    sec, nsec = divmod(to_nanoseconds(sim_time_s), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def tf_message(sim_time_s: float, frames: Iterable[Frame]) -> dict[str, Any]:
    """A `foxglove.FrameTransforms` message from (parent, child, xyz, quat_xyzw) tuples."""
    stamp = foxglove_time(sim_time_s)
    transforms = []
    for parent, child, xyz, quat in frames:
        x, y, z = (float(v) for v in xyz)
        qx, qy, qz, qw = (float(v) for v in quat)
        transforms.append(
            {
                "timestamp": stamp,
                "parent_frame_id": parent,
                "child_frame_id": child,
                "translation": {"x": x, "y": y, "z": z},
                "rotation": {"x": qx, "y": qy, "z": qz, "w": qw},
            }
        )
    return {"transforms": transforms}


def log_message(
    sim_time_s: float, text: str, level: str = "INFO", name: str = "contactplan"
) -> dict[str, Any]:
    """A `foxglove.Log` message (shown by Foxglove's Log panel)."""
    return {
        "timestamp": foxglove_time(sim_time_s),
        "level": LOG_LEVELS[level],
        "message": text,
        "name": name,
        "file": "",
        "line": 0,
    }


def _default(value: Any) -> Any:
    """orjson fallback: numpy values it does not serialize natively (non-contiguous arrays)."""
    if isinstance(value, np.ndarray):
        return np.ascontiguousarray(value).tolist()
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"cannot log a value of type {type(value).__name__}")


def encode(message: Mapping[str, Any]) -> bytes:
    """JSON bytes of a message; numpy arrays become lists, NaN and infinities become null."""
    return orjson.dumps(message, default=_default, option=orjson.OPT_SERIALIZE_NUMPY)


class RunLogger:
    """Writes one run.mcap. Use as a context manager so the file is finished on any exit.

    Not thread-safe: log from one thread (the control loop's).
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = 1 << 20,
        flush_period_s: float = 0.1,
        compression: str = "zstd",
        validate: bool = False,
    ) -> None:
        """`validate` checks each message against its topic's schema (slow: for tests)."""
        if flush_period_s <= 0:
            raise ValueError("flush_period_s must be > 0")
        if compression not in _COMPRESSION:
            raise ValueError(f"compression must be one of {sorted(_COMPRESSION)}")
        if not hasattr(Writer, "flush"):  # Writer.flush() closes the open chunk
            raise RuntimeError("contactplan.log needs mcap>=1.6 (Writer.flush)")
        self.path = os.fspath(path)
        self._file = open(self.path, "wb")  # closed by finish()
        self._writer = Writer(
            self._file, chunk_size=chunk_size, compression=_COMPRESSION[compression]
        )
        self._flush_period_ns = to_nanoseconds(flush_period_s)
        self._chunk_start_ns: int | None = None  # log time of the open chunk's first message
        self._schema_ids: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        self._validators: dict[str, Any] | None = {} if validate else None
        self._finished = False
        self.messages_written = 0
        # Ctrl-C deferral (see module docstring), active between __enter__ and __exit__.
        self._critical = False
        self._pending_signal: int | None = None
        self._previous_handler: Any = None
        self._writer.start(library=f"contactplan/{__version__}; {LIBRARY_IDENTIFIER}")
        self._writer.add_metadata(
            FORMAT_METADATA, {"format": LOG_FORMAT, "time": "simulated time since run start"}
        )

    # --- context manager and Ctrl-C ------------------------------------------------------------

    def __enter__(self) -> RunLogger:
        if threading.current_thread() is threading.main_thread():
            previous = signal.getsignal(signal.SIGINT)
            if callable(previous):  # SIG_IGN / SIG_DFL: nothing raises into us
                self._previous_handler = previous
                signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.finish()

    def _on_sigint(self, signum: int, frame: FrameType | None) -> None:
        if self._critical:
            self._pending_signal = signum
        else:
            self._previous_handler(signum, frame)

    def _leave_critical(self) -> None:
        self._critical = False
        if self._pending_signal is not None and self._previous_handler is not None:
            signum, self._pending_signal = self._pending_signal, None
            self._previous_handler(signum, None)

    # --- writing -------------------------------------------------------------------------------

    def _channel(self, topic: str) -> int:
        spec = schema_for(topic)
        schema_id = self._schema_ids.get(spec.name)
        if schema_id is None:
            schema_id = self._writer.register_schema(
                spec.name, SCHEMA_ENCODING, orjson.dumps(spec.schema)
            )
            self._schema_ids[spec.name] = schema_id
        channel_id = self._writer.register_channel(topic, MESSAGE_ENCODING, schema_id)
        self._channels[topic] = channel_id
        self._sequence[channel_id] = 0
        return channel_id

    def _validate(self, topic: str, data: bytes) -> None:
        assert self._validators is not None
        validator = self._validators.get(topic)
        if validator is None:
            from jsonschema import Draft202012Validator  # dev dependency, only when asked

            validator = Draft202012Validator(schema_for(topic).schema)
            self._validators[topic] = validator
        error = next(iter(validator.iter_errors(orjson.loads(data))), None)
        if error is not None:
            where = "/".join(str(p) for p in error.absolute_path) or "(root)"
            raise ValueError(
                f"{topic}: message does not match its schema at {where}: {error.message}"
            )

    def log(self, topic: str, sim_time_s: float, message: Mapping[str, Any]) -> None:
        """Log `message` (a JSON-able mapping; numpy arrays allowed) on `topic` at sim time."""
        if self._finished:
            raise RuntimeError(f"{self.path}: logger already finished")
        t_ns = to_nanoseconds(sim_time_s)
        data = encode(message)
        if self._validators is not None:
            self._validate(topic, data)
        self._critical = True
        try:
            if self._chunk_start_ns is None:
                self._chunk_start_ns = t_ns
            elif t_ns - self._chunk_start_ns >= self._flush_period_ns:
                self._writer.flush()  # close the chunk: everything before t_ns reaches the OS
                self._chunk_start_ns = t_ns
            channel_id = self._channels.get(topic)
            if channel_id is None:
                channel_id = self._channel(topic)
            sequence = self._sequence[channel_id]
            self._sequence[channel_id] = sequence + 1
            self._writer.add_message(channel_id, t_ns, data, t_ns, sequence)
            self.messages_written += 1
        finally:
            self._leave_critical()

    def log_tf(self, sim_time_s: float, frames: Iterable[Frame], topic: str = "/tf") -> None:
        """Log the transforms (parent, child, xyz, quat_xyzw) as `foxglove.FrameTransforms`."""
        self.log(topic, sim_time_s, tf_message(sim_time_s, frames))

    def phase(self, sim_time_s: float, phase: str, event: str, reason: str = "") -> None:
        """Log a state-machine event on /phase, and as a line of text on /log for Foxglove."""
        self.log("/phase", sim_time_s, {"phase": phase, "event": event, "reason": reason})
        level = "WARNING" if event == "abort" else "INFO"
        text = f"{event} {phase}" + (f": {reason}" if reason else "")
        self.log("/log", sim_time_s, log_message(sim_time_s, text, level))

    def attach(self, name: str, data: bytes, media_type: str, sim_time_s: float = 0.0) -> None:
        """Store a file (task, robot, environment, plan) inside the log."""
        self._check_open()
        self._critical = True
        try:
            t_ns = to_nanoseconds(sim_time_s)
            self._writer.add_attachment(t_ns, t_ns, name, media_type, bytes(data))
            self._file.flush()
        finally:
            self._leave_critical()

    def metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Store a named string -> string map (e.g. command line, versions, seeds)."""
        self._check_open()
        if not all(isinstance(k, str) and isinstance(v, str) for k, v in data.items()):
            raise TypeError("metadata keys and values must be strings")
        self._critical = True
        try:
            self._writer.add_metadata(name, dict(data))
            self._file.flush()
        finally:
            self._leave_critical()

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the OS."""
        self._check_open()
        self._critical = True
        try:
            self._writer.flush()
            self._chunk_start_ns = None
        finally:
            self._leave_critical()

    def _check_open(self) -> None:
        if self._finished:
            raise RuntimeError(f"{self.path}: logger already finished")

    @property
    def finished(self) -> bool:
        return self._finished

    def finish(self) -> None:
        """Write the summary and indexes, sync and close the file. Idempotent."""
        if self._finished:
            return
        self._finished = True
        self._critical = True
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()
            if self._previous_handler is not None:
                signal.signal(signal.SIGINT, self._previous_handler)
            self._leave_critical()
            self._previous_handler = None
