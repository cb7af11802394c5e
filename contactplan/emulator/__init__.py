"""PyBullet hardware emulator: the `Hardware` the controller runs on in simulation.

PyBullet's C code prints its build time on file descriptor 1 when first imported; the
import below silences it, so `--json` output on stdout stays pure JSON.
"""

import os
import sys


def _import_pybullet_quietly() -> None:
    if "pybullet" in sys.modules:
        return
    try:
        sys.stdout.flush()
        saved = os.dup(1)
    except (OSError, ValueError):  # no real stdout (e.g. captured): nothing to protect
        import pybullet  # noqa: F401

        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        import pybullet  # noqa: F401
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


_import_pybullet_quietly()

from contactplan.emulator.emulator import ContactTruth, Emulator, Truth  # noqa: E402
from contactplan.emulator.faults import (  # noqa: E402
    ContactLoss,
    Faults,
    FrictionPatch,
    InertiaError,
    Placement,
    Push,
)
from contactplan.emulator.render import Camera, render_configuration  # noqa: E402
from contactplan.emulator.sensors import SensorNoise  # noqa: E402

__all__ = [
    "Camera",
    "ContactLoss",
    "ContactTruth",
    "Emulator",
    "Faults",
    "FrictionPatch",
    "InertiaError",
    "Placement",
    "Push",
    "SensorNoise",
    "Truth",
    "render_configuration",
]
