"""PyBullet hardware emulator: the `Hardware` the controller runs on in simulation."""

from contactplan.emulator.emulator import ContactTruth, Emulator, Truth
from contactplan.emulator.render import Camera, render_configuration
from contactplan.emulator.sensors import SensorNoise

__all__ = ["Camera", "ContactTruth", "Emulator", "SensorNoise", "Truth", "render_configuration"]
