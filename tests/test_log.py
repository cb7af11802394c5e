"""run.mcap logging: round trip, official-reader compatibility, crash recovery, schemas.

The official `mcap` seeking reader (summary + indexes) is the oracle for finished files; for
truncated files the oracle is the full file's chunk and attachment indexes: a truncated copy
must yield exactly the messages of the chunks that end before the cut.
"""

from __future__ import annotations

import math
import os
import random
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from jsonschema import Draft202012Validator
from mcap.reader import make_reader

from contactplan.log import (
    TOPICS,
    LogPass,
    RunLogger,
    inspect_log,
    read_attachments,
    read_messages,
    read_metadata,
    repair,
    schema_for,
    to_nanoseconds,
)
from contactplan.log.schemas import GENERIC

DT = 1e-3
N_JOINTS = 30
JOINTS = [f"joint_{i:02d}" for i in range(N_JOINTS)]
LINKS = ["pelvis"] + [f"link_{i:02d}" for i in range(N_JOINTS)]

Logged = tuple[str, float, dict[str, Any]]


def _quat(angle: float, axis: int) -> list[float]:
    q = [0.0, 0.0, 0.0, math.cos(angle / 2)]
    q[axis] = math.sin(angle / 2)
    return q


def tick_messages(k: int) -> list[Logged]:
    """What one 1 kHz control tick k logs: joint and base topics every tick, slower ones less.

    Deterministic in k, so a child process and the test agree on every byte.
    """
    t = k * DT
    phase = np.arange(N_JOINTS) * 0.1
    q = 0.3 * np.sin(2 * math.pi * 0.5 * t + phase)
    dq = 0.3 * math.pi * np.cos(2 * math.pi * 0.5 * t + phase)
    tau = 50.0 * np.sin(t + phase)
    base = [0.1 * t, 0.02 * math.sin(t), 0.9 + 0.01 * math.cos(3 * t)]
    out: list[Logged] = [
        (
            "/joint_states",
            t,
            {"name": JOINTS, "position": q, "velocity": dq, "effort": tau},
        ),
        (
            "/joint_commands",
            t,
            {"name": JOINTS, "position": q + 1e-3, "velocity": dq, "effort": tau[::-1]},
        ),
        (
            "/truth/base",
            t,
            {
                "position": base,
                "orientation": _quat(0.1 * t, 2),
                "linear_velocity": [0.1, 0.02 * math.cos(t), -0.03 * math.sin(3 * t)],
                "angular_velocity": [0.0, 0.0, 0.05],
            },
        ),
        (
            "/estimate/base",
            t,
            {
                "position": [base[0] + 1e-3, base[1], base[2] - 2e-3],
                "linear_velocity": [0.1, 0.0, 0.0],
                "reference_point": [0.0, 0.12, 0.0],
            },
        ),
        ("/desired/base", t, {"position": [0.1 * t, 0.0, 0.9]}),
        (
            "/sensors/foot_ft",
            t,
            {
                "sensors": [
                    {
                        "name": "left",
                        "upward_force": 850.0 + 10 * math.sin(t),
                        "force": [1.0, -2.0, 850.0 + 10 * math.sin(t)],
                        "torque": [0.1, 0.2, 0.0],
                        "frame": "l_sole",
                    },
                    {"name": "right", "upward_force": 857.0},
                ]
            },
        ),
        (
            "/sensors/imu",
            t,
            {
                "orientation": [0.0, 0.0, math.sin(0.05 * t), math.cos(0.05 * t)],
                "angular_velocity": [0.0, 0.0, 0.1],
                "linear_acceleration": [0.02, -0.01, 9.81],
            },
        ),
    ]
    if k % 10 == 0:
        out.append(
            (
                "/contacts/truth",
                t,
                {
                    "contacts": [
                        {"link": "link_05", "body": "floor", "normal_force": 851.5, "points": 4},
                        {
                            "link": "link_11",
                            "body": "floor",
                            "normal_force": 855.5,
                            "position": [0.0, -0.12, 0.0],
                        },
                    ]
                },
            )
        )
    if k % 10 == 5:
        out.append(
            (
                "/desired/points",
                t,
                {
                    "model_base": {"position": base, "orientation": _quat(0.1 * t, 2)},
                    "points": [
                        {"name": "r_foot_sole", "position": [0.3, -0.5, 0.4 + 0.01 * t],
                         "velocity": [0.0, 0.0, 0.01], "model_position": [0.3, -0.48, 0.4],
                         "support": False},
                    ],
                },
            )
        )
    if k % 20 == 0:
        frames = [("world", "pelvis", base, _quat(0.1 * t, 2))]
        frames += [
            (LINKS[i], LINKS[i + 1], [0.0, 0.0, -0.05], _quat(float(q[i]), i % 3))
            for i in range(N_JOINTS)
        ]
        from contactplan.log import tf_message

        out.append(("/tf", t, tf_message(t, frames)))
    if k % 250 == 0:
        out.append(("/phase", t, {"phase": f"p{k // 250}", "event": "enter", "reason": ""}))
    return out


def ticks(first: int, last: int) -> Iterator[Logged]:
    for k in range(first, last):
        yield from tick_messages(k)


def _plain(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def as_json(message: dict[str, Any]) -> Any:
    """What a message looks like after the JSON round trip (numpy arrays become lists)."""
    return orjson.loads(orjson.dumps(_plain(message)))


def expected(messages: list[Logged]) -> list[tuple[str, int, Any]]:
    return [(topic, to_nanoseconds(t), as_json(m)) for topic, t, m in messages]


def recovered(path: Path) -> list[tuple[str, int, Any]]:
    return [(topic, to_nanoseconds(t), m) for topic, t, m in read_messages(path)]


def official(path: Path) -> tuple[Any, list[tuple[str, int, Any]]]:
    """Summary and messages (file order) from the official seeking reader."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        messages = [
            (channel.topic, message.log_time, orjson.loads(message.data))
            for _, channel, message in reader.iter_messages(log_time_order=False)
        ]
    return summary, messages


def write_run(path: Path, n_ticks: int, **kwargs: Any) -> list[Logged]:
    logged = list(ticks(0, n_ticks))
    with RunLogger(path, **kwargs) as log:
        log.attach("task.yaml", b"name: demo\nphases: []\n", "application/yaml")
        log.metadata("run", {"task": "demo", "seed": "0"})
        for i, (topic, t, message) in enumerate(logged):
            log.log(topic, t, message)
            if i == len(logged) // 2:
                log.attach("plan.json", orjson.dumps({"format": "x"}), "application/json")
        log.log(
            "/run/summary",
            logged[-1][1],
            {
                "success": True,
                "reason": "done",
                "sim_time_s": logged[-1][1],
                "wall_time_s": 0.5,
                "real_time_factor": logged[-1][1] / 0.5,
            },
        )
    return logged


# --- round trip and the official reader --------------------------------------------------------


def test_round_trip_all_topics_matches_the_official_reader(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    logged = write_run(path, 400, validate=True)
    want = expected(logged)
    got = recovered(path)
    assert got[:-1] == want
    assert got[-1][0] == "/run/summary" and got[-1][2]["success"] is True
    assert {topic for topic, _, _ in got} == set(TOPICS) - {"/log"}

    summary, messages = official(path)
    assert messages == got  # same content, and file order is log-time order here
    assert summary.statistics.message_count == len(got)
    assert len(summary.chunk_indexes) >= 4  # 0.4 s at a 0.1 s flush period
    assert all(index.message_index_offsets for index in summary.chunk_indexes)
    names = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert names["/tf"] == "foxglove.FrameTransforms"
    assert all(names[topic] == schema_for(topic).name for topic in names)
    assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
    assert {c.message_encoding for c in summary.channels.values()} == {"json"}

    assert [(a.name, a.media_type) for a in read_attachments(path)] == [
        ("task.yaml", "application/yaml"),
        ("plan.json", "application/json"),
    ]
    assert read_metadata(path)["run"] == {"task": "demo", "seed": "0"}
    info = inspect_log(path)
    assert info.finished and info.problem is None and info.messages == len(got)


def test_messages_come_back_in_log_time_order(tmp_path: Path) -> None:
    path = tmp_path / "order.mcap"
    with RunLogger(path) as log:
        for t in (0.02, 0.01, 0.01, 0.03, 0.015):
            log.log("/desired/base", t, {"position": [t, 0.0, 0.0]})
    got = [(t, m["position"][0]) for _, t, m in read_messages(path)]
    assert got == sorted(got, key=lambda x: x[0]) and len(got) == 5


def test_unknown_topics_and_numpy_views_are_logged(tmp_path: Path) -> None:
    path = tmp_path / "extra.mcap"
    matrix = np.arange(12.0).reshape(3, 4)
    with RunLogger(path) as log:
        log.log("/debug/anything", 0.0, {"column": matrix[:, 1], "n": np.int64(3)})
    summary, messages = official(path)
    assert messages == [("/debug/anything", 0, {"column": [1.0, 5.0, 9.0], "n": 3})]
    assert [s.name for s in summary.schemas.values()] == [GENERIC.name]


def test_exception_inside_the_context_still_finishes_the_file(tmp_path: Path) -> None:
    path = tmp_path / "boom.mcap"
    with pytest.raises(RuntimeError, match="controller diverged"):
        with RunLogger(path) as log:
            for topic, t, message in ticks(0, 120):
                log.log(topic, t, message)
            raise RuntimeError("controller diverged")
    summary, messages = official(path)
    assert summary is not None and len(messages) == len(list(ticks(0, 120)))


# --- crash safety ------------------------------------------------------------------------------


def test_open_file_holds_everything_older_than_one_flush_period(tmp_path: Path) -> None:
    for period in (0.1, 0.03):
        path = tmp_path / f"live_{period}.mcap"
        log = RunLogger(path, flush_period_s=period)
        logged: list[Logged] = []
        for k in range(0, 437):
            logged += tick_messages(k)
            for topic, t, message in tick_messages(k):
                log.log(topic, t, message)
        # The writer is still open: read what a crash right now would leave behind.
        got = recovered(path)
        last_ns = to_nanoseconds(436 * DT)
        must = [m for m in expected(logged) if m[1] <= last_ns - to_nanoseconds(period)]
        assert got == expected(logged)[: len(got)]
        assert len(got) >= len(must) > 0
        assert not inspect_log(path).finished
        log.finish()


def _chunk_spans(path: Path) -> tuple[list[tuple[int, int, int]], list[tuple[int, str]]]:
    """(end offset, first and last log time) of each chunk, (end offset, name) of attachments."""
    summary, _ = official(path)
    chunks = sorted(
        (c.chunk_start_offset + c.chunk_length, c.message_start_time, c.message_end_time)
        for c in summary.chunk_indexes
    )
    for (_, _, end), (_, start, _) in zip(chunks, chunks[1:], strict=False):
        assert end < start  # disjoint time spans: a message's chunk is known by its time
    attachments = sorted((a.offset + a.length, a.name) for a in summary.attachment_indexes)
    return chunks, attachments


def test_one_pass_gives_what_the_separate_readers_give(tmp_path: Path) -> None:
    """`LogPass` (the replay's single scan): its messages of some topics, and the info,
    metadata and attachments it fills on the way, equal those of the separate readers, on a
    finished file and on one cut in its middle."""
    path = tmp_path / "run.mcap"
    write_run(path, 300, flush_period_s=0.05)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[: path.stat().st_size // 2])
    for log in (path, cut):
        scan = LogPass(log, topics={"/joint_states", "/phase"})
        messages = list(scan.messages())
        assert messages == list(read_messages(log, topics={"/joint_states", "/phase"}))
        assert messages and {m.topic for m in messages} <= {"/joint_states", "/phase"}
        assert scan.metadata == read_metadata(log)
        assert scan.attachments == read_attachments(log)
        assert scan.info == inspect_log(log)


def test_truncated_files_yield_every_complete_chunk(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    write_run(path, 450, flush_period_s=0.05)
    data = path.read_bytes()
    chunks, attachments = _chunk_spans(path)
    _, all_messages = official(path)
    assert len(chunks) >= 8

    rng = random.Random(7)
    cuts = {0, 3, 8, 9, 20, len(data) - 1, len(data) - 30}
    cuts |= {end + d for end, _, _ in chunks for d in (-1, 0, 1)}
    cuts |= {rng.randrange(len(data)) for _ in range(25)}
    cut_path = tmp_path / "cut.mcap"
    for cut in sorted(cuts):
        cut_path.write_bytes(data[:cut])
        spans = [(lo, hi) for end, lo, hi in chunks if end <= cut]
        want = [m for m in all_messages if any(lo <= m[1] <= hi for lo, hi in spans)]
        got = recovered(cut_path)
        assert got == want, f"cut at byte {cut}"
        assert [a.name for a in read_attachments(cut_path)] == [
            name for end, name in attachments if end <= cut
        ]
        assert not inspect_log(cut_path).finished


def test_corrupt_chunk_stops_the_scan_and_keeps_what_precedes_it(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    write_run(path, 300, flush_period_s=0.1)
    chunks, _ = _chunk_spans(path)
    data = bytearray(path.read_bytes())
    end_second, _, _ = chunks[1]
    data[end_second - 100] ^= 0xFF  # inside the second chunk's compressed data
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    _, all_messages = official(path)
    lo, hi = chunks[0][1], chunks[0][2]
    assert recovered(bad) == [m for m in all_messages if lo <= m[1] <= hi]
    info = inspect_log(bad)
    assert not info.finished and info.problem and "corrupt" in info.problem


def test_repair_makes_a_truncated_file_whole(tmp_path: Path) -> None:
    path = tmp_path / "full.mcap"
    write_run(path, 300, flush_period_s=0.1)
    data = path.read_bytes()
    chunks, _ = _chunk_spans(path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: chunks[2][0] + 50])
    with pytest.raises(Exception):  # noqa: B017 - the official reader refuses the cut file
        official(cut)
    fixed = tmp_path / "fixed.mcap"
    info = repair(cut, fixed)
    summary, messages = official(fixed)
    assert messages == recovered(cut) and len(messages) == info.messages > 0
    assert summary.statistics.message_count == len(messages)
    assert inspect_log(fixed).finished
    assert [a.name for a in read_attachments(fixed)] == [a.name for a in read_attachments(cut)]
    assert read_metadata(fixed) == read_metadata(cut)
    assert {s.name for s in summary.schemas.values()} >= {"foxglove.FrameTransforms"}


CHILD = """
import sys, time
sys.path.insert(0, {tests!r})
from test_log import tick_messages
from contactplan.log import RunLogger

path, marker, then = sys.argv[1], int(sys.argv[2]), sys.argv[3]
with RunLogger(path, flush_period_s=0.1, chunk_size=1 << 24) as log:  # size never flushes
    for k in range(1_000_000):
        for topic, t, message in tick_messages(k):
            log.log(topic, t, message)
        if k == marker:
            print("MARK", flush=True)
            if then == "wait":  # the signal finds the writer idle, its last chunk open
                time.sleep(30)
    print("END", flush=True)
"""


def _run_child(path: Path, marker: int, sig: int, then: str) -> subprocess.CompletedProcess[str]:
    """Run a logging child; signal it once it has logged tick `marker` (then waits or logs on)."""
    script = CHILD.format(tests=str(Path(__file__).parent))
    child = subprocess.Popen(
        [sys.executable, "-c", script, str(path), str(marker), then],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert child.stdout is not None
    line = child.stdout.readline()
    assert line == "MARK\n", child.stderr.read() if child.stderr else line
    os.kill(child.pid, sig)  # the child keeps logging until the signal lands
    out, err = child.communicate(timeout=30)
    return subprocess.CompletedProcess(child.args, child.returncode, line + out, err)


def test_killed_process_leaves_all_but_the_last_flush_period(tmp_path: Path) -> None:
    for marker, then in ((250, "wait"), (433, "log")):
        path = tmp_path / f"killed_{marker}.mcap"
        result = _run_child(path, marker, signal.SIGKILL, then)
        assert result.returncode == -signal.SIGKILL and "END" not in result.stdout
        got = recovered(path)
        want = expected(list(ticks(0, max(marker + 1, len(got) // 6 + 10))))
        assert got == want[: len(got)]  # an exact prefix of what was logged
        deadline = to_nanoseconds(marker * DT - 0.1)  # logged before the kill, flushed since
        assert len(got) >= sum(1 for m in want if m[1] <= deadline)
        assert not inspect_log(path).finished


def test_ctrl_c_finishes_the_file(tmp_path: Path) -> None:
    for marker, then in ((120, "wait"), (301, "log"), (517, "log")):
        path = tmp_path / f"interrupted_{marker}.mcap"
        result = _run_child(path, marker, signal.SIGINT, then)
        assert result.returncode != 0 and "KeyboardInterrupt" in result.stderr
        summary, messages = official(path)
        assert summary.statistics.message_count == len(messages)
        assert messages[-1][1] >= to_nanoseconds(marker * DT)
        want = expected(list(ticks(0, max(marker + 1, len(messages) // 6 + 10))))
        assert messages == want[: len(messages)]
        assert inspect_log(path).finished


# --- schemas -----------------------------------------------------------------------------------


def _foxglove_dialect_errors(node: dict[str, Any], where: str) -> list[str]:
    """What Foxglove's JSON Schema parser would reject (it reads a narrow subset)."""
    if node.get("type") != "object" or not isinstance(node.get("properties"), dict):
        return [f"{where}: objects need type object and properties"]
    errors = []
    for name, field in node["properties"].items():
        path = f"{where}.{name}"
        if "oneOf" in field:
            if not all(isinstance(alt.get("const"), int) for alt in field["oneOf"]):
                errors.append(f"{path}: oneOf must be integer constants")
            continue
        kind = field.get("type")
        if kind == "object":
            errors += _foxglove_dialect_errors(field, path)
        elif kind == "array":
            item = field.get("items", {})
            if item.get("type") == "object":
                errors += _foxglove_dialect_errors(item, path + "[]")
            elif item.get("type") not in ("boolean", "string", "number", "integer"):
                errors.append(f"{path}: array items need a single scalar or object type")
        elif kind not in ("boolean", "string", "number", "integer"):
            errors.append(f"{path}: unsupported type {kind!r}")
    return errors


@pytest.mark.parametrize("topic", sorted(TOPICS) + ["(generic)"])
def test_schemas_are_valid_json_schema_and_foxglove_readable(topic: str) -> None:
    spec = GENERIC if topic == "(generic)" else TOPICS[topic]
    Draft202012Validator.check_schema(spec.schema)
    assert _foxglove_dialect_errors(spec.schema, topic) == []


def test_every_logged_message_matches_its_schema() -> None:
    messages = list(ticks(0, 260))
    assert {topic for topic, _, _ in messages} == set(TOPICS) - {"/log", "/run/summary"}
    validators = {topic: Draft202012Validator(s.schema) for topic, s in TOPICS.items()}
    for topic, _, message in messages:
        validators[topic].validate(as_json(message))


def test_phase_helper_and_validation_reject_bad_messages(tmp_path: Path) -> None:
    path = tmp_path / "v.mcap"
    with RunLogger(path, validate=True) as log:
        log.phase(0.5, "sit", "enter")
        log.phase(1.5, "sit", "abort", "timeout")
        bad = [
            ("/truth/base", {"position": [0, 0], "orientation": [0, 0, 0, 1]}),
            ("/phase", {"phase": "sit", "event": "paused", "reason": ""}),
            ("/run/summary", {"success": True, "reason": "", "sim_time_s": 1.0}),
            ("/desired/base", {"position": [0, 0, 1], "typo": 1}),
        ]
        for topic, message in bad:
            with pytest.raises(ValueError, match=topic):
                log.log(topic, 2.0, message)
    got = list(read_messages(path))
    assert [(m.topic, m.message.get("event"), m.message.get("level")) for m in got] == [
        ("/phase", "enter", None),
        ("/log", None, 2),
        ("/phase", "abort", None),
        ("/log", None, 3),
    ]
    assert got[3].message["message"] == "abort sit: timeout"
    assert got[3].message["timestamp"] == {"sec": 1, "nsec": 500_000_000}


def test_not_an_mcap_file_is_an_error_but_an_empty_one_is_not(tmp_path: Path) -> None:
    from contactplan.log import LogFormatError

    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    assert list(read_messages(empty)) == [] and not inspect_log(empty).finished
    text = tmp_path / "notes.mcap"
    text.write_text("hello, this is not a log\n")
    with pytest.raises(LogFormatError):
        list(read_messages(text))


def test_ctrl_c_during_a_write_lands_after_the_record_is_complete(tmp_path: Path) -> None:
    path = tmp_path / "sigint.mcap"
    handler = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        with RunLogger(path) as log:
            log.log("/desired/base", 0.0, {"position": [0.0, 0.0, 0.9]})
            add_message = log._writer.add_message

            def interrupted(*args: Any) -> None:
                os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C arrives mid-write
                add_message(*args)

            log._writer.add_message = interrupted  # type: ignore[method-assign]
            log.log("/desired/base", 0.001, {"position": [0.0, 0.0, 0.91]})
            pytest.fail("KeyboardInterrupt was swallowed")
    assert signal.getsignal(signal.SIGINT) is handler  # restored on exit
    _, messages = official(path)
    assert [t for _, t, _ in messages] == [0, 1_000_000]
