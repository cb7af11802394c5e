"""Halton contact-region sampling: spread, determinism, bounds and continuation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import qmc

from contactplan.plan.sampling import halton, sample_rectangle


@pytest.mark.parametrize("n", [16, 50, 200])
@pytest.mark.parametrize("scramble", [False, True])
def test_lower_discrepancy_than_uniform_random(n: int, scramble: bool) -> None:
    points = halton(n, skip=1, scramble=scramble, seed=3)
    ours = qmc.discrepancy(points)
    rng = np.random.default_rng(12345)
    random_mean = np.mean([qmc.discrepancy(rng.random((n, 2))) for _ in range(20)])
    assert ours < 0.5 * random_mean


def test_first_points_are_the_textbook_halton_sequence() -> None:
    # Radical inverses in bases 2 and 3 written out by hand.
    expected = np.array(
        [[0.0, 0.0], [1 / 2, 1 / 3], [1 / 4, 2 / 3], [3 / 4, 1 / 9], [1 / 8, 4 / 9], [5 / 8, 7 / 9]]
    )
    np.testing.assert_allclose(halton(6), expected, rtol=0, atol=1e-15)


@pytest.mark.parametrize("scramble", [False, True])
def test_deterministic_for_a_seed(scramble: bool) -> None:
    a = halton(64, scramble=scramble, seed=7)
    b = halton(64, scramble=scramble, seed=7)
    np.testing.assert_array_equal(a, b)


def test_scrambling_depends_on_seed() -> None:
    a = halton(64, scramble=True, seed=1)
    b = halton(64, scramble=True, seed=2)
    assert not np.allclose(a, b)
    assert not np.allclose(a, halton(64))


@pytest.mark.parametrize("scramble", [False, True])
@pytest.mark.parametrize(("n", "k"), [(1, 1), (10, 5), (37, 100)])
def test_skip_continues_the_sequence(scramble: bool, n: int, k: int) -> None:
    longer = halton(n + k, scramble=scramble, seed=11)
    np.testing.assert_array_equal(halton(n, skip=k, scramble=scramble, seed=11), longer[k:])


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_unit_cube_bounds_and_shape(dim: int) -> None:
    points = halton(500, dim=dim, scramble=True, seed=5)
    assert points.shape == (500, dim)
    assert np.all(points >= 0.0) and np.all(points < 1.0)
    assert len(np.unique(points, axis=0)) == 500


def test_rectangle_bounds_and_spread() -> None:
    center, size = np.array([0.3, -1.2]), np.array([0.2, 0.05])
    points = sample_rectangle(center, size, 300, skip=1, scramble=True, seed=4)
    assert points.shape == (300, 2)
    low, high = center - size / 2, center + size / 2
    assert np.all(points >= low - 1e-12) and np.all(points <= high + 1e-12)
    # Low discrepancy survives the affine map: every quarter of the rectangle gets ~1/4.
    quadrant = (points[:, 0] > center[0]).astype(int) * 2 + (points[:, 1] > center[1])
    counts = np.bincount(quadrant, minlength=4)
    assert np.all(np.abs(counts - 75) <= 4)


def test_rectangle_matches_unit_samples_and_skip() -> None:
    unit = halton(20, skip=3, scramble=True, seed=9)
    points = sample_rectangle([1.0, 2.0], [4.0, 0.0], 20, skip=3, scramble=True, seed=9)
    np.testing.assert_allclose(points[:, 0], 1.0 + (unit[:, 0] - 0.5) * 4.0)
    np.testing.assert_array_equal(points[:, 1], np.full(20, 2.0))


@pytest.mark.parametrize(
    "kwargs",
    [
        {"center_uv": [0.0], "size_uv": [1.0, 1.0], "n": 3},
        {"center_uv": [0.0, 0.0], "size_uv": [-1.0, 1.0], "n": 3},
        {"center_uv": [0.0, np.nan], "size_uv": [1.0, 1.0], "n": 3},
        {"center_uv": [0.0, 0.0], "size_uv": [1.0, 1.0], "n": -1},
        {"center_uv": [0.0, 0.0], "size_uv": [1.0, 1.0], "n": 3, "skip": -2},
    ],
)
def test_rejects_bad_input(kwargs: dict) -> None:
    with pytest.raises(ValueError):
        sample_rectangle(**kwargs)


@pytest.mark.parametrize("dim", [1, 2, 3, 7])
def test_unscrambled_sequence_is_scipys_to_the_bit(dim: int) -> None:
    """The unscrambled sequence is computed without scipy (its import is slow): the same
    doubles as `scipy.stats.qmc.Halton`, fast-forwarded or not."""
    for skip in (0, 1, 13, 400):
        for n in (0, 1, 40, 3000):
            engine = qmc.Halton(dim, scramble=False)
            if skip:
                engine.fast_forward(skip)
            expected = engine.random(n)
            ours = halton(n, dim=dim, skip=skip)
            assert ours.shape == expected.shape and ours.dtype == expected.dtype
            assert np.array_equal(ours.view(np.uint64), expected.view(np.uint64))
