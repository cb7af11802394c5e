"""The load balance's integral: the CoM target moves towards the foot that carries too little,
by the centre-of-pressure error times the gain per second, bounded, and holds when the split
of the load says nothing (one loaded foot, or the body not on its feet)."""

from __future__ import annotations

import numpy as np
import pytest

from contactplan.control.balance import LoadBalance, centre_of_pressure
from contactplan.spec.task import LoadBalanceSpec

FEET = {"l_foot": np.array([0.0, 0.1, 0.0]), "r_foot": np.array([0.0, -0.1, 0.0])}
WEIGHT = 1000.0


def test_centre_of_pressure_is_the_force_weighted_mean() -> None:
    cop = centre_of_pressure({"l_foot": 300.0, "r_foot": 100.0}, FEET)
    assert cop == pytest.approx([0.0, 0.05])
    assert centre_of_pressure({"l_foot": 0.0, "r_foot": 0.0}, FEET) is None


def test_the_target_moves_towards_the_underloaded_foot_and_stops_at_its_limit() -> None:
    balance = LoadBalance(LoadBalanceSpec(gain=0.5, limit=0.03), WEIGHT, dt=0.001)
    planned = {"l_foot": 500.0, "r_foot": 500.0}  # the plan: centred
    measured = {"l_foot": 700.0, "r_foot": 300.0}  # the body sits 4 cm to the left
    offset = balance.update(planned, measured, FEET)
    assert balance.error == pytest.approx([0.0, -0.04])
    assert offset == pytest.approx([0.0, -0.5 * 0.04 * 0.001, 0.0])  # to the right, no z
    for _ in range(999):
        offset = balance.update(planned, measured, FEET)
    assert offset[1] == pytest.approx(-0.02)  # 1 s at 0.5/s of a 4 cm error
    for _ in range(3000):
        offset = balance.update(planned, measured, FEET)
    assert np.linalg.norm(offset) == pytest.approx(0.03)  # bounded


def test_the_offset_holds_when_the_split_says_nothing() -> None:
    balance = LoadBalance(LoadBalanceSpec(gain=1.0), WEIGHT, dt=0.01)
    balance.update({"l_foot": 500.0, "r_foot": 500.0}, {"l_foot": 800.0, "r_foot": 200.0},
                   FEET)
    held = balance.offset.copy()
    assert held[1] < 0.0
    # one supporting foot: its own centre of pressure is the whole body's
    assert balance.update({"l_foot": 1000.0}, {"l_foot": 1000.0, "r_foot": 0.0},
                          FEET) == pytest.approx(held)
    # the feet carry less than min_load of the weight (a hip still on its seat)
    assert balance.update({"l_foot": 200.0, "r_foot": 200.0}, {"l_foot": 300.0, "r_foot": 50.0},
                          FEET) == pytest.approx(held)
