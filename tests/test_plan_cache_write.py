"""Two processes caching the same plan at once (two runs of one task, parallel test workers)
leave one whole plan file and nothing else: each writes its own temporary file and renames
it over the target, so a reader never sees half a plan and neither writer loses its file."""

from __future__ import annotations

import json
import multiprocessing
from pathlib import Path
from typing import Any

from contactplan.plan.planfile import PLAN_FORMAT, read_plan, write_plan

WRITES = 40


def _document(tag: int) -> dict:
    # big enough (~1 MB) that two writers overlap
    return {"format": PLAN_FORMAT, "tag": tag,
            "phases": [{"name": f"p{k}", "candidates": [{"q": [0.1 * i] * 40} for i in range(60)]}
                       for k in range(9)]}


def _writer(path: str, tag: int, start: Any) -> None:
    start.wait()
    document = _document(tag)
    for _ in range(WRITES):
        write_plan(document, Path(path))


def test_concurrent_writers_leave_one_whole_plan(tmp_path: Path) -> None:
    path = tmp_path / "cache" / "plan.json"
    context = multiprocessing.get_context("spawn")
    start = context.Event()
    writers = [context.Process(target=_writer, args=(str(path), tag, start)) for tag in (1, 2)]
    for writer in writers:
        writer.start()
    start.set()
    seen = 0
    while any(writer.is_alive() for writer in writers):
        if path.is_file():  # a reader in between: always a whole file
            document = json.loads(path.read_text())
            assert document["tag"] in (1, 2)
            seen += 1
    for writer in writers:
        writer.join()
        assert writer.exitcode == 0  # neither writer's rename failed
    assert json.loads(path.read_text())["tag"] in (1, 2)
    assert sorted(p.name for p in path.parent.iterdir()) == ["plan.json"]  # no leftovers
    assert seen > 0
    assert read_plan(path)["format"] == PLAN_FORMAT
