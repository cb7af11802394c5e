"""The load balance's integral: the CoM target moves towards where the plan wants the feet's
centre of pressure, by the error times the gain per second, bounded, and holds when the
feet do not carry the body. (On the emulator, against the real centre of mass:
tests/test_load_balance_emulator.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from contactplan.control.balance import LoadBalance, centre_of_pressure, planned_pressure_centres
from contactplan.spec.task import LoadBalanceSpec

LEFT, RIGHT = np.array([0.0, 0.1, 0.0]), np.array([0.0, -0.1, 0.0])
WEIGHT = 1000.0


def test_centre_of_pressure_is_the_force_weighted_mean() -> None:
    cop = centre_of_pressure({"l_foot": (300.0, LEFT), "r_foot": (100.0, RIGHT)})
    assert cop == pytest.approx([0.0, 0.05])
    assert centre_of_pressure({"l_foot": (0.0, LEFT)}) is None


def test_the_target_moves_towards_the_planned_centre_of_pressure_and_stops_at_its_limit(
        ) -> None:
    balance = LoadBalance(LoadBalanceSpec(gain=0.5, limit=0.03), WEIGHT, dt=0.001)
    planned = {"l_foot": (500.0, LEFT), "r_foot": (500.0, RIGHT)}  # the plan: centred
    measured = {"l_foot": (700.0, LEFT), "r_foot": (300.0, RIGHT)}  # the body 4 cm left
    offset = balance.update(planned, measured)
    assert balance.error == pytest.approx([0.0, -0.04])
    assert offset == pytest.approx([0.0, -0.5 * 0.04 * 0.001, 0.0])  # to the right, no z
    for _ in range(999):
        offset = balance.update(planned, measured)
    # the planned distribution is solved where the offset has moved the model: what is left
    # of the error is 4 cm minus the offset, so it closes at 0.5/s
    assert offset[1] == pytest.approx(-0.04 * (1.0 - np.exp(-0.5)), rel=1e-3)
    for _ in range(3000):
        offset = balance.update(planned, measured)
    assert np.linalg.norm(offset) == pytest.approx(0.03)  # bounded


def test_one_foot_counts_with_its_own_centre_of_pressure() -> None:
    balance = LoadBalance(LoadBalanceSpec(gain=1.0), WEIGHT, dt=0.01)
    # standing on the right foot, the plan at its middle, the load on its inner edge
    offset = balance.update({"r_foot": (1000.0, RIGHT)},
                            {"r_foot": (1000.0, RIGHT + [0.0, 0.03, 0.0])})
    assert offset[1] == pytest.approx(-0.03 * 0.01)


def test_the_offset_holds_while_the_feet_do_not_carry_the_body() -> None:
    balance = LoadBalance(LoadBalanceSpec(gain=1.0), WEIGHT, dt=0.01)
    balance.update({"l_foot": (500.0, LEFT), "r_foot": (500.0, RIGHT)},
                   {"l_foot": (800.0, LEFT), "r_foot": (200.0, RIGHT)})
    held = balance.offset.copy()
    assert held[1] < 0.0
    # the feet carry less than min_load of the weight (a hip still on its seat)
    assert balance.update({"l_foot": (200.0, LEFT), "r_foot": (200.0, RIGHT)},
                          {"l_foot": (300.0, LEFT), "r_foot": (50.0, RIGHT)}
                          ) == pytest.approx(held)


def test_planned_centre_of_pressure_lies_between_the_loaded_corners_on_the_placed_sole(
        ) -> None:
    offsets = {"l_foot": {"fl": np.array([0.1, 0.05, 0.0]), "fr": np.array([0.1, -0.05, 0.0]),
                          "bl": np.array([-0.1, 0.05, 0.0]), "br": np.array([-0.1, -0.05, 0.0])}}
    forces = {"fl": np.array([0.0, 0.0, 300.0]), "fr": np.array([0.0, 0.0, 100.0]),
              "bl": np.array([0.0, 0.0, -5.0])}  # a pull counts as nothing; br carries none
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # sole yawed 90 deg
    placed = planned_pressure_centres(["l_foot"], forces, offsets,
                                      {"l_foot": (np.array([1.0, 2.0, 0.0]), turn)})
    force, point = placed["l_foot"]
    assert force == pytest.approx(400.0)
    # in the sole frame (0.1, 0.025): the toe edge, a quarter of the way to the left corner
    assert point == pytest.approx([1.0 - 0.025, 2.0 + 0.1, 0.0])
