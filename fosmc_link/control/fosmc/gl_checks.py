"""Argument and sample checks of the streaming D^beta operators
(`fosmc_link.control.fosmc.fractional`): each returns the checked value or raises
ValueError with what was expected, before the operator's state changes."""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: Up to this many channels the finiteness of a sample is checked in Python (faster).
_PYTHON_CHECK_CHANNELS = 16


def check_beta(beta: float) -> float:
    try:
        order = float(beta)
    except (TypeError, ValueError):
        raise ValueError(f"beta must be a real number in [0, 1), got {beta!r}") from None
    if not (0.0 <= order < 1.0):
        raise ValueError(f"beta must be in [0, 1), got {beta!r}")
    return order



def check_step(step_s: float) -> float:
    try:
        step = float(step_s)
    except (TypeError, ValueError):
        raise ValueError(f"step_s must be a positive number of seconds, got {step_s!r}") from None
    if not (math.isfinite(step) and step > 0.0):
        raise ValueError(f"step_s must be a finite positive number of seconds, got {step_s!r}")
    return step


def check_channels(channels: int) -> int:
    if isinstance(channels, bool) or not isinstance(channels, int | np.integer):
        raise ValueError(f"channels must be an integer >= 1, got {channels!r}")
    if channels < 1:
        raise ValueError(f"channels must be an integer >= 1, got {channels!r}")
    return int(channels)


def checked_floats(values: list[float], channels: int) -> list[float]:
    """`values` if it holds `channels` finite real numbers, else ValueError."""
    try:
        ok = len(values) == channels and all(map(math.isfinite, values))
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(f"values must be {channels} finite floats, got {values!r}")
    return values


def coerce_sample(value: npt.ArrayLike, channels: int, scalar_buffer: FloatArray) -> FloatArray:
    """Return ``value`` as a finite float64 array of shape (channels,), or raise ValueError.

    A Python/NumPy scalar is accepted only when ``channels == 1``; it is written into
    ``scalar_buffer`` to avoid an allocation. Arrays are not copied.
    """
    if channels == 1 and isinstance(value, float | int) and not isinstance(value, bool):
        scalar = float(value)
        if not math.isfinite(scalar):
            raise ValueError(f"value must be finite, got {scalar!r}")
        scalar_buffer[0] = scalar
        return scalar_buffer
    try:
        sample = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"value must be a float or an array of shape ({channels},), got {value!r}"
        ) from None
    if sample.shape != (channels,):
        if channels == 1 and sample.shape == ():
            sample = sample.reshape(1)
        else:
            raise ValueError(
                f"value must have shape ({channels},) (one entry per channel), "
                f"got shape {sample.shape}"
            )
    # For a few channels a Python-level check is ~4x cheaper than np.isfinite(x).all().
    finite = (
        all(map(math.isfinite, sample.tolist()))
        if channels <= _PYTHON_CHECK_CHANNELS
        else bool(np.isfinite(sample).all())
    )
    if not finite:
        raise ValueError(f"value must be finite (no NaN or inf), got {sample!r}")
    return sample


def coerce_batch(values: npt.ArrayLike, channels: int) -> FloatArray:
    """Return ``values`` as a finite float64 array of shape (n, channels), or raise ValueError."""
    try:
        batch = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(
            f"values must be an array of shape (n, {channels}), got {type(values).__name__}"
        ) from None
    if batch.ndim == 1 and channels == 1:
        batch = batch.reshape(-1, 1)
    if batch.ndim != 2 or batch.shape[1] != channels:
        raise ValueError(f"values must have shape (n, {channels}), got shape {batch.shape}")
    if not np.isfinite(batch).all():
        raise ValueError("values must be finite (no NaN or inf)")
    return batch
