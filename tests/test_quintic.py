"""The supervisor's quintic (strategy.demonstration.Quintic) against the polynomial it stands for."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.polynomial import polynomial as P

from wam_tt.strategy.demonstration import Quintic, eval_quintic, quintic_coefficients


@pytest.fixture
def boundary():
    rng = np.random.default_rng(7)
    start = tuple(rng.normal(0, s, 7) for s in (1.0, 3.0, 40.0))
    end = tuple(rng.normal(0, s, 7) for s in (1.0, 3.0, 40.0))
    return 0.37, start, end


def test_meets_both_boundary_states(boundary):
    duration, start, end = boundary
    quintic = Quintic(quintic_coefficients(duration, start, end))
    for t, state in ((0.0, start), (duration, end)):
        for got, want in zip(quintic(t), state):
            np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def test_position_velocity_acceleration_are_the_polynomial_and_its_derivatives(boundary):
    """numpy's own polynomial evaluation of the coefficients and of their derivatives is the reference."""
    duration, start, end = boundary
    coef = quintic_coefficients(duration, start, end)
    t = np.linspace(0.0, duration, 23)
    pos, vel, acc = Quintic(coef)(t)
    assert pos.shape == vel.shape == acc.shape == (23, 7)
    for j in range(7):
        c = coef[:, j]
        np.testing.assert_allclose(pos[:, j], P.polyval(t, c), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(vel[:, j], P.polyval(t, P.polyder(c)), rtol=1e-12, atol=1e-10)
        np.testing.assert_allclose(acc[:, j], P.polyval(t, P.polyder(c, 2)), rtol=1e-12, atol=1e-9)


def test_a_scalar_time_gives_single_rows_equal_to_the_batch(boundary):
    duration, start, end = boundary
    coef = quintic_coefficients(duration, start, end)
    t = np.array([0.0, 0.1, 0.25])
    batch = eval_quintic(coef, t)
    for i, ti in enumerate(t):
        single = Quintic(coef)(float(ti))
        for got, rows in zip(single, batch):
            assert got.shape == (7,)
            np.testing.assert_array_equal(got, rows[i])


def test_one_time_is_the_batch_row_bit_for_bit_compiled_or_not(boundary, python_then_compiled):
    """`Quintic.at` (the supervisor's every control step, a kernel) against the batch evaluation, as Python and
    compiled."""
    duration, start, end = boundary
    coef = quintic_coefficients(duration, start, end)
    t = np.random.default_rng(2).uniform(0.0, duration, 200)
    batch = eval_quintic(coef, t)

    def at_each():
        quintic = Quintic(coef)
        return [quintic.at(float(ti)) for ti in t]

    for form in python_then_compiled(at_each):
        for i, single in enumerate(form):
            for got, rows in zip(single, batch):
                np.testing.assert_array_equal(got, rows[i])
