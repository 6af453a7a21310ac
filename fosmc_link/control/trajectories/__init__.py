"""Reference trajectories for the fractional-order sliding-mode quadrotor controller.

Every trajectory is *pure*: :meth:`values` maps a time in seconds to 18 floats
(position and its first four time derivatives plus yaw and its first two
derivatives, in `FLAT_VALUES`' order), the float path the controller reads every
tick; :meth:`update` gives the same numbers as a :class:`FlatOutput` record
(`flat_output`; `flat_values` is its inverse).  There are no clocks, files or
hidden state.

Frame and units
---------------
All quantities are expressed in the world frame of Shi et al., "Adaptive
Fractional-Order Sliding Mode Control ... of a Quadrotor", IEEE Access 2020:

* ``x`` forward / north, ``y`` left / west, ``z`` **up** (right-handed);
* lengths in metres, time in seconds, angles in radians;
* yaw ``psi`` is the rotation about the up (``z``) axis, positive
  counter-clockwise seen from above (from ``x`` towards ``y``).

Conventions shared by all trajectories
--------------------------------------
* All derivatives are analytic (closed form), never finite differences.
* ``values(t_s)`` and ``update(t_s)`` raise :class:`ValueError` for a non-finite
  ``t_s``.
* For ``t_s < 0`` the value at ``t = 0`` is held: ``values(t_s)`` returns
  exactly ``values(0.0)`` (derivatives included).
* The arrays of a :class:`FlatOutput` are float64, shape ``(3,)`` and
  read-only, so the frozen dataclass really is immutable.

Adding a trajectory: one module in this package (a frozen dataclass deriving from
`FlatTrajectory`, with ``values(t_s) -> 18 floats`` (through `base._flat`) and
``duration_s``, built from `base`) and one line in `_KINDS` below.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from typing import Any

from fosmc_link.control.trajectories.base import (
    FLAT_VALUES,
    SEPTIC_PEAK_RATIO,
    FlatOutput,
    FlatTrajectory,
    Trajectory,
    flat_output,
    flat_values,
)
from fosmc_link.control.trajectories.circle import Circle
from fosmc_link.control.trajectories.figure_eight import FigureEight
from fosmc_link.control.trajectories.helix import PaperHelix
from fosmc_link.control.trajectories.hover import Hover
from fosmc_link.control.trajectories.waypoints import Waypoints

__all__ = [
    "FLAT_VALUES",
    "SEPTIC_PEAK_RATIO",
    "TRAJECTORY_KINDS",
    "Circle",
    "FigureEight",
    "FlatOutput",
    "FlatTrajectory",
    "Hover",
    "PaperHelix",
    "Trajectory",
    "Waypoints",
    "flat_output",
    "flat_values",
    "make_trajectory",
]

_KINDS: Mapping[str, Callable[..., Any]] = {
    "hover": Hover,
    "paper_helix": PaperHelix,
    "circle": Circle,
    "figure8": FigureEight,
    "waypoints": Waypoints,
}

#: Accepted ``kind`` strings of :func:`make_trajectory`.
TRAJECTORY_KINDS: tuple[str, ...] = tuple(_KINDS)


def _init_params(cls: Any) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls) if f.init)


def make_trajectory(kind: str, **params: Any) -> Trajectory:
    """Build a trajectory by name.

    Args:
        kind: one of ``"hover"``, ``"paper_helix"``, ``"circle"``, ``"figure8"``,
            ``"waypoints"``.
        **params: constructor parameters of the corresponding class
            (:class:`Hover`, :class:`PaperHelix`, :class:`Circle`,
            :class:`FigureEight`, :class:`Waypoints`); units as in their names.

    Raises:
        ValueError: unknown ``kind``, unknown parameter name (the message lists
            the allowed ones), or an invalid parameter value.
    """
    if not isinstance(kind, str) or kind not in _KINDS:
        raise ValueError(
            f"unknown trajectory kind {kind!r}; allowed kinds: {', '.join(TRAJECTORY_KINDS)}"
        )
    cls = _KINDS[kind]
    allowed = _init_params(cls)
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise ValueError(
            f"unknown parameter(s) {', '.join(unknown)} for trajectory kind {kind!r}; "
            f"allowed parameters: {', '.join(allowed)}"
        )
    if kind == "waypoints" and "points_m" not in params:
        raise ValueError("trajectory kind 'waypoints' requires parameter points_m")
    traj: Trajectory = cls(**params)
    return traj
