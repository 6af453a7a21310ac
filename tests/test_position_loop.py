"""fosmc_link.control.position_loop: the command filter against its closed form, its written-out
two-channel path against the general one, and the loop's frozen gains."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fosmc_link.control.model import QuadModel
from fosmc_link.control.position_loop import CommandFilter, PositionGains, PositionLoop


def test_command_filter_step_response_is_the_closed_form():
    """From rest at 0 toward a held 1: x(t) = 1 - (1 + w t) e^(-w t), x' = w^2 t e^(-w t),
    the critically damped pair integrated exactly (no discretisation error)."""
    w, h = 40.0, 0.004
    f = CommandFilter(w, h, 1)
    f.reset([0.0])
    for n in range(1, 200):
        (x,), (v,), (a,) = f.update([1.0])
        t = n * h
        assert x == pytest.approx(1.0 - (1.0 + w * t) * math.exp(-w * t), abs=1e-13)
        assert v == pytest.approx(w * w * t * math.exp(-w * t), abs=1e-11)
        assert a == pytest.approx(w * w * (1.0 - x) - 2.0 * w * v, abs=1e-9)


def test_two_channel_path_equals_the_general_one():
    a, b = CommandFilter(40.0, 0.004, 2), CommandFilter(40.0, 0.004, 2)
    rng = np.random.default_rng(2)
    for _ in range(500):
        t0, t1 = rng.normal(0.0, 0.3, 2).tolist()
        x, v, acc = a.update([t0, t1])
        assert b.update2(t0, t1) == (*x, *v, *acc)


def test_position_loop_gains_are_read_at_construction():
    loop = PositionLoop(QuadModel.default(), PositionGains(kp=4.0), 0.004)
    assert loop.gains.kp == 4.0
    with pytest.raises(AttributeError):
        loop.gains = PositionGains()  # type: ignore[misc]
    with pytest.raises(AttributeError):
        loop.model = QuadModel.default()  # type: ignore[misc]
