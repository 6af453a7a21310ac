"""fosmc_link.control.position_loop: the command filter against its closed form, and the loop's
frozen gains."""

from __future__ import annotations

import math

import pytest

from fosmc_link.control.model import QuadModel
from fosmc_link.control.position_loop import CommandFilter, PositionGains, PositionLoop


def test_command_filter_step_response_is_the_closed_form():
    """From rest at 0 toward a held 1: x(t) = 1 - (1 + w t) e^(-w t), x' = w^2 t e^(-w t),
    the critically damped pair integrated exactly (no discretisation error); both channels
    alike, each on its own target."""
    w, h = 40.0, 0.004
    f = CommandFilter(w, h)
    f.reset([0.0, 0.0])
    for n in range(1, 200):
        x, x2, v, v2, a, a2 = f.update(1.0, -2.0)
        t = n * h
        assert x == pytest.approx(1.0 - (1.0 + w * t) * math.exp(-w * t), abs=1e-13)
        assert v == pytest.approx(w * w * t * math.exp(-w * t), abs=1e-11)
        assert a == pytest.approx(w * w * (1.0 - x) - 2.0 * w * v, abs=1e-9)
        assert (x2, v2, a2) == pytest.approx((-2.0 * x, -2.0 * v, -2.0 * a), abs=1e-9)


def test_command_filter_starts_at_its_first_target():
    f = CommandFilter(40.0, 0.004)
    assert f.update(0.3, -0.1) == pytest.approx((0.3, -0.1, 0.0, 0.0, 0.0, 0.0), abs=1e-12)


def test_position_loop_gains_are_read_at_construction():
    loop = PositionLoop(QuadModel.default(), PositionGains(kp=4.0), 0.004)
    assert loop.gains.kp == 4.0
    with pytest.raises(AttributeError):
        loop.gains = PositionGains()  # type: ignore[misc]
    with pytest.raises(AttributeError):
        loop.model = QuadModel.default()  # type: ignore[misc]
