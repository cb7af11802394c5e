"""Suite-wide setup.

Ctrl-C is Python's KeyboardInterrupt only where SIGINT is not ignored, and a suite started in
the background (`pytest &` in a script) starts with it ignored, as do the processes it
starts: the tests that press Ctrl-C (on the log writer, on `contactplan edit`) would then wait
for an interrupt that never comes. Each test process takes the interactive handler, so it and
every child it starts (which begins with the default action and installs Python's own) behave
as in a terminal.
"""

from __future__ import annotations

import signal

signal.signal(signal.SIGINT, signal.default_int_handler)
