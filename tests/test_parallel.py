"""Pool workers end with the process that started them (contactplan/parallel.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

# a parent that starts a pool the way contactplan does, hands each worker an endless job
# that first writes the worker's pid, then waits to be killed
PARENT = textwrap.dedent("""
    import multiprocessing, os, sys, time
    from concurrent.futures import ProcessPoolExecutor
    from contactplan.parallel import exit_with_parent

    def job(folder):
        with open(os.path.join(folder, str(os.getpid())), "w"):
            pass
        time.sleep(600)

    if __name__ == "__main__":
        initializer = exit_with_parent if sys.argv[2] == "watched" else None
        context = multiprocessing.get_context(sys.argv[3])
        pool = ProcessPoolExecutor(2, mp_context=context, initializer=initializer,
                                   initargs=(os.getpid(),) if initializer else ())
        for _ in range(2):
            pool.submit(job, sys.argv[1])
        time.sleep(600)
""")


def _alive(pid: int) -> bool:
    """Running (a zombie, dead but not yet reaped by whoever adopted it, is not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    stat = Path(f"/proc/{pid}/stat")
    try:
        return not stat.exists() or stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError):
        return False


def _workers_after_parent_killed(tmp_path: Path, mode: str, method: str) -> list[int]:
    """Start the parent, wait for both workers, SIGKILL the parent; the workers still
    alive 3 s later (the ones left behind are killed before returning)."""
    script = tmp_path / "parent.py"
    script.write_text(PARENT)
    folder = tmp_path / "pids"
    folder.mkdir()
    parent = subprocess.Popen([sys.executable, str(script), str(folder), mode, method])
    try:
        deadline = time.monotonic() + 60
        while len(list(folder.iterdir())) < 2:
            assert time.monotonic() < deadline, "the workers did not start"
            assert parent.poll() is None, "the parent failed"
            time.sleep(0.05)
        pids = [int(p.name) for p in folder.iterdir()]
        assert all(_alive(pid) for pid in pids)
    finally:
        parent.send_signal(signal.SIGKILL)
        parent.wait()
    time.sleep(3.0)
    alive = [pid for pid in pids if _alive(pid)]
    for pid in alive:
        os.kill(pid, signal.SIGKILL)
    return alive


@pytest.mark.parametrize("method", ["spawn", "fork"])  # the campaign's, the planner's
def test_workers_end_when_their_parent_is_killed(tmp_path: Path, method: str) -> None:
    assert _workers_after_parent_killed(tmp_path, "watched", method) == []


def test_without_the_watch_workers_outlive_a_killed_parent(tmp_path: Path) -> None:
    """The failure the watch prevents (so the test above can fail)."""
    assert len(_workers_after_parent_killed(tmp_path, "bare", "fork")) == 2


def test_a_parent_that_died_before_the_worker_started_is_noticed() -> None:
    """The pool passes its own pid; a worker whose parent is already another process ends."""
    code = ("import time; from contactplan.parallel import exit_with_parent; "
            "exit_with_parent(parent=-1, period=0.05); time.sleep(30)")
    started = time.monotonic()
    result = subprocess.run([sys.executable, "-c", code], timeout=20)
    assert result.returncode == 1 and time.monotonic() - started < 10
