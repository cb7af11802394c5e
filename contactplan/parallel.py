"""Worker processes that do not outlive the command that started them.

A process pool's workers are separate processes: when the command that owns the pool is
killed outright (`kill`, a job scheduler's time limit, a cancelled CI job; Ctrl-C reaches
the whole process group and is not the problem), its workers are re-parented and go on
planning or simulating, each burning a core, until their queue runs dry. Every pool of
contactplan (the plan's candidates, a campaign's trials) starts its workers with
`exit_with_parent`, which watches the parent and ends the worker as soon as it is gone.
"""

from __future__ import annotations

import os
import threading
import time

CHECK_PERIOD = 0.5  # s between two looks at the parent


def _watch(parent: int, period: float) -> None:
    while True:
        time.sleep(period)
        if os.getppid() != parent:  # re-parented: the process that started us has died
            os._exit(1)


def exit_with_parent(parent: int | None = None, period: float = CHECK_PERIOD) -> None:
    """Pool initializer: end this worker within `period` of its parent's death.

    `parent`: the pid of the process that made the pool (`os.getpid()` there, passed in the
    pool's `initargs`, so a parent that died before the worker got here is noticed too);
    None takes the worker's parent at start-up. A daemon thread compares it with the
    worker's current parent (a dead parent's children are adopted by another process);
    `os._exit` ends the worker without the pool machinery's clean-up, which would wait on
    the dead parent's pipes.
    """
    if parent is None:
        parent = os.getppid()
    threading.Thread(target=_watch, args=(parent, period), daemon=True,
                     name="exit-with-parent").start()
