"""External disturbances as forces and moments on the simulated vehicle.

A `Disturbance` is evaluated at the simulation time and gives a `DisturbanceSample`:
the force at the CG in NED and the moment in FRD body axes, which
`sitl.plant.JsbsimQuad.set_disturbance` takes, and the same disturbance as the
paper's d_x, d_y, d_z (m/s^2, world x north, y west, z up) and d_phi, d_theta,
d_psi (rad/s^2, body x forward, y left, z up) of Eq. 9-10: the truth a disturbance
estimator is compared with. NED/FRD flip y and z, so

    force_ned = m * (d_x, -d_y, -d_z)      moment_frd = (Ix d_phi, -Iy d_theta, -Iz d_psi)

The angular terms are body-axis accelerations; Eq. 10 adds them to the Euler-angle
accelerations, which agree near hover.

Kinds (`make_disturbance`): ``none``; ``sinusoid`` (Example 2 of Shi et al. 2020:
d = amplitude * sin(omega (t - start_s) + phase) on the chosen channels, zero before
start_s); ``constant`` (a force and/or moment held over [start_s, end_s)); ``gust``
(a "1-cosine" discrete gust force F(t) = peak/2 * (1 - cos(2 pi (t - start_s) /
duration)) along a NED direction for start_s <= t < start_s + duration).

Each kind gives its values as floats (`sim_values`: force NED in N then moment FRD in
N*m, the plant's input at every physics step; `paper_values`: d_x..d_psi, the log's truth);
`evaluate` builds the `DisturbanceSample` record from them, for code that wants arrays.
Arrays in a sample are read-only.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Sequence
from typing import Any, NamedTuple, Protocol, runtime_checkable

import numpy as np

from sitl.aircraft import AircraftParams
from sitl.state import read_only_vector

PAPER_CHANNELS = ("x", "y", "z", "phi", "theta", "psi")
#: paper frame -> NED/FRD, per channel of (d_x, d_y, d_z, d_phi, d_theta, d_psi)
_FLIP = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


class DisturbanceSample(NamedTuple):
    """One evaluation of a disturbance. Arrays are read-only. A NamedTuple: immutable, and
    a third of a frozen dataclass's construction cost."""

    force_ned_n: np.ndarray  # (3,) at the CG, NED
    moment_frd_n_m: np.ndarray  # (3,) FRD body axes
    paper_accel: np.ndarray  # (6,) d_x, d_y, d_z (m/s^2), d_phi, d_theta, d_psi (rad/s^2)


@runtime_checkable
class Disturbance(Protocol):
    def sim_values(self, t_s: float) -> tuple[float, ...]: ...

    def paper_values(self, t_s: float) -> tuple[float, ...]: ...

    def evaluate(self, t_s: float) -> DisturbanceSample: ...

    def sim_steps(self, first_step: int, n_steps: int, dt_s: float) -> list[tuple[float, ...]]:
        ...


class _FromValues:
    """`evaluate` for a disturbance that gives `sim_values` and `paper_values`: the record of
    the floats (views of one read-only buffer)."""

    def sim_values(self, t_s: float) -> tuple[float, ...]:
        raise NotImplementedError

    def paper_values(self, t_s: float) -> tuple[float, ...]:
        raise NotImplementedError

    def evaluate(self, t_s: float) -> DisturbanceSample:
        a = read_only_vector(*self.sim_values(t_s), *self.paper_values(t_s))
        return DisturbanceSample(a[0:3], a[3:6], a[6:12])

    def static_between(self, t0_s: float, t1_s: float) -> bool:
        """True when the values cannot change in [t0_s, t1_s) (the vehicle then evaluates
        them once per tick); a disturbance that can say so overrides this."""
        return False

    def sim_steps(self, first_step: int, n_steps: int, dt_s: float) -> list[tuple[float, ...]]:
        """`sim_values` at each of `n_steps` physics steps from `first_step` (at
        t = step * dt_s): a tick's worth in one call; a kind evaluated at every step
        overrides it with a loop of its own, the same numbers without a call per step."""
        values_at = self.sim_values
        return [values_at((first_step + k) * dt_s) for k in range(n_steps)]


def _check_number(name: str, value: object, *, minimum: float | None = None,
                  strict: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    x = float(value)
    if not math.isfinite(x):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if minimum is not None and (x <= minimum if strict else x < minimum):
        raise ValueError(f"{name} must be {'>' if strict else '>='} {minimum:g}, got {value!r}")
    return x


def _check_vector(name: str, value: object) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}") from None
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    return a


def _check_window(start_s: object, end_s: object) -> tuple[float, float | None]:
    start = _check_number("start_s", start_s, minimum=0.0)
    if end_s is None:
        return start, None
    end = _check_number("end_s", end_s)
    if end <= start:
        raise ValueError(f"end_s must be later than start_s ({start:g}), got {end_s!r}")
    return start, end


class _Scaling:
    """Converts between the paper's accelerations and NED/FRD forces and moments."""

    def __init__(self, params: AircraftParams) -> None:
        if not isinstance(params, AircraftParams):
            raise ValueError(f"params must be AircraftParams, got {type(params).__name__}")
        m = params.mass_kg
        ix, iy, iz = params.inertia_kg_m2
        scale = np.array([m, m, m, ix, iy, iz])
        self.to_sim = _FLIP * scale  # paper accel -> (force_ned, moment_frd)
        self.to_paper = _FLIP / scale


_ZERO_VALUES = (0.0,) * 6


class NoDisturbance(_FromValues):
    """Nothing: zero force and moment at all times."""

    def __init__(self, params: AircraftParams | None = None) -> None:
        self.params = params

    def sim_values(self, t_s: float) -> tuple[float, ...]:
        return _ZERO_VALUES

    def paper_values(self, t_s: float) -> tuple[float, ...]:
        return _ZERO_VALUES

    def static_between(self, t0_s: float, t1_s: float) -> bool:
        return True

    def __repr__(self) -> str:
        return "NoDisturbance()"


class PaperSinusoid(_FromValues):
    """Example 2 of Shi et al.: d = amplitude * sin(omega (t - start_s) + phase_rad).

    Each listed channel of (d_x, d_y, d_z) in m/s^2 and (d_phi, d_theta, d_psi) in
    rad/s^2 gets the same signal; the others are zero, as is everything before start_s.
    """

    def __init__(
        self,
        params: AircraftParams,
        amplitude: float = 0.5,
        omega_rad_s: float = 0.05 * math.pi,
        channels: Sequence[str] | str = PAPER_CHANNELS,
        start_s: float = 0.0,
        phase_rad: float = 0.0,
    ) -> None:
        self._scaling = _Scaling(params)
        self.amplitude = _check_number("amplitude", amplitude)
        self.omega_rad_s = _check_number("omega_rad_s", omega_rad_s, minimum=0.0)
        self.start_s = _check_number("start_s", start_s, minimum=0.0)
        self.phase_rad = _check_number("phase_rad", phase_rad)
        if isinstance(channels, str):  # "x,y,z" from a command line or mission file
            channels = [c.strip() for c in channels.split(",") if c.strip()]
        try:
            chans = tuple(channels)
        except TypeError:
            raise ValueError(f"channels must be a sequence of {PAPER_CHANNELS}, "
                             f"got {channels!r}") from None
        if not chans:
            raise ValueError(f"channels must name at least one of {PAPER_CHANNELS}")
        for c in chans:
            if c not in PAPER_CHANNELS:
                raise ValueError(f"unknown disturbance channel {c!r}; expected any of "
                                 f"{PAPER_CHANNELS}")
        if len(set(chans)) != len(chans):
            raise ValueError(f"channels must not repeat, got {chans}")
        self.channels = chans
        self._mask = np.array([1.0 if c in chans else 0.0 for c in PAPER_CHANNELS])
        self._mask_values = tuple(self._mask.tolist())
        self._sim_unit = tuple((self._mask * self._scaling.to_sim).tolist())

    def paper_values(self, t_s: float) -> tuple[float, ...]:
        """d_x, d_y, d_z (m/s^2), d_phi, d_theta, d_psi (rad/s^2) at `t_s`."""
        return _sinusoid_values(t_s, self.start_s, self.amplitude, self.omega_rad_s,
                                self.phase_rad, self._mask_values)

    def sim_values(self, t_s: float) -> tuple[float, ...]:
        """Force NED (N) and moment FRD (N*m) at `t_s` (called at every physics step)."""
        return _sinusoid_values(t_s, self.start_s, self.amplitude, self.omega_rad_s,
                                self.phase_rad, self._sim_unit)

    def sim_steps(self, first_step: int, n_steps: int, dt_s: float) -> list[tuple[float, ...]]:
        """`sim_values` at each of `n_steps` physics steps from `first_step` (t = step * dt_s),
        in one loop: the vehicle's tick (a call per step cost more than the sine)."""
        return _sinusoid_steps(first_step, n_steps, dt_s, self.start_s, self.amplitude,
                               self.omega_rad_s, self.phase_rad, self._sim_unit)

    def __repr__(self) -> str:
        return (f"PaperSinusoid(amplitude={self.amplitude:g}, omega_rad_s={self.omega_rad_s:g}, "
                f"channels={self.channels}, start_s={self.start_s:g}, "
                f"phase_rad={self.phase_rad:g})")


def _sinusoid_values(t_s: float, start_s: float, amplitude: float, omega_rad_s: float,
                     phase_rad: float, unit: tuple[float, ...]) -> tuple[float, ...]:
    """PaperSinusoid's six floats at `t_s`: `unit` (the six channels per unit of the signal)
    times amplitude * sin(omega (t - start_s) + phase), zero before start_s."""
    if t_s < start_s:
        return _ZERO_VALUES
    s = amplitude * math.sin(omega_rad_s * (t_s - start_s) + phase_rad)
    a, b, c, d, e, f = unit
    return (a * s, b * s, c * s, d * s, e * s, f * s)


def _sinusoid_steps(first_step: int, n_steps: int, dt_s: float, start_s: float,
                    amplitude: float, omega_rad_s: float, phase_rad: float,
                    unit: tuple[float, ...]) -> list[tuple[float, ...]]:
    """`_sinusoid_values` at each of `n_steps` physics steps from `first_step`
    (t = step * dt_s), in one call (compiled, the calls per step are C's)."""
    return [_sinusoid_values((first_step + k) * dt_s, start_s, amplitude, omega_rad_s,
                             phase_rad, unit) for k in range(n_steps)]


class ConstantDisturbance(_FromValues):
    """A force (NED, N) and/or moment (FRD, N*m) held for start_s <= t < end_s."""

    def __init__(
        self,
        params: AircraftParams,
        force_ned_n: Sequence[float] = (0.0, 0.0, 0.0),
        moment_frd_n_m: Sequence[float] = (0.0, 0.0, 0.0),
        start_s: float = 0.0,
        end_s: float | None = None,
    ) -> None:
        scaling = _Scaling(params)
        self.start_s, self.end_s = _check_window(start_s, end_s)
        fm = np.concatenate([_check_vector("force_ned_n", force_ned_n),
                             _check_vector("moment_frd_n_m", moment_frd_n_m)])
        self._sim = tuple(fm.tolist())
        self._paper = tuple((fm * scaling.to_paper).tolist())

    def _on(self, t_s: float) -> bool:
        return self.start_s <= t_s and (self.end_s is None or t_s < self.end_s)

    def sim_values(self, t_s: float) -> tuple[float, ...]:
        return self._sim if self._on(t_s) else _ZERO_VALUES

    def paper_values(self, t_s: float) -> tuple[float, ...]:
        return self._paper if self._on(t_s) else _ZERO_VALUES

    def __repr__(self) -> str:
        return (f"ConstantDisturbance(force_ned_n={list(self._sim[:3])}, "
                f"moment_frd_n_m={list(self._sim[3:])}, "
                f"start_s={self.start_s:g}, end_s={self.end_s})")


class Gust(_FromValues):
    """A "1-cosine" discrete gust force at the CG.

    F(t) = peak_force_n / 2 * (1 - cos(2 pi (t - start_s) / duration_s)) along the unit
    vector of `direction_ned`, for start_s <= t < start_s + duration_s; zero otherwise.
    It rises smoothly from zero, peaks at mid-duration and falls back to zero.
    """

    def __init__(
        self,
        params: AircraftParams,
        direction_ned: Sequence[float] = (1.0, 0.0, 0.0),
        peak_force_n: float = 1.0,
        start_s: float = 0.0,
        duration_s: float = 1.0,
    ) -> None:
        self._scaling = _Scaling(params)
        d = _check_vector("direction_ned", direction_ned)
        norm = float(np.linalg.norm(d))
        if norm == 0.0:
            raise ValueError("direction_ned must be a non-zero vector")
        self.direction_ned = _read_only(d / norm)
        self.peak_force_n = _check_number("peak_force_n", peak_force_n, minimum=0.0)
        self.start_s = _check_number("start_s", start_s, minimum=0.0)
        self.duration_s = _check_number("duration_s", duration_s, minimum=0.0, strict=True)
        self._zero_moment = np.zeros(3)

    def force_n(self, t_s: float) -> float:
        """Magnitude of the gust force at t_s (N)."""
        tau = t_s - self.start_s
        if tau < 0.0 or tau >= self.duration_s:
            return 0.0
        return 0.5 * self.peak_force_n * (1.0 - math.cos(2.0 * math.pi * tau / self.duration_s))

    def _force_moment(self, t_s: float) -> np.ndarray | None:
        f = self.force_n(t_s)
        if f == 0.0:
            return None
        return np.concatenate([self.direction_ned * f, self._zero_moment])

    def sim_values(self, t_s: float) -> tuple[float, ...]:
        fm = self._force_moment(t_s)
        return _ZERO_VALUES if fm is None else tuple(fm.tolist())

    def paper_values(self, t_s: float) -> tuple[float, ...]:
        fm = self._force_moment(t_s)
        return _ZERO_VALUES if fm is None else tuple((fm * self._scaling.to_paper).tolist())

    def __repr__(self) -> str:
        return (f"Gust(direction_ned={self.direction_ned.tolist()}, "
                f"peak_force_n={self.peak_force_n:g}, start_s={self.start_s:g}, "
                f"duration_s={self.duration_s:g})")


_KINDS: dict[str, type] = {
    "none": NoDisturbance,
    "sinusoid": PaperSinusoid,
    "constant": ConstantDisturbance,
    "gust": Gust,
}
#: the kinds `make_disturbance` builds: adding one is one class and one entry above
DISTURBANCE_KINDS = tuple(_KINDS)


def make_disturbance(kind: str, params: AircraftParams, **kw: Any) -> Disturbance:
    """Build a disturbance by name: "none", "sinusoid", "constant" or "gust".

    Keyword arguments are those of the class (other than `params`); an unknown kind or
    parameter raises ValueError naming it and the allowed ones.
    """
    cls = _KINDS.get(kind)  # type: ignore[arg-type]
    if cls is None:
        raise ValueError(f"unknown disturbance kind {kind!r}; expected one of {DISTURBANCE_KINDS}")
    allowed = [n for n in inspect.signature(cls).parameters if n != "params"]
    unknown = sorted(set(kw) - set(allowed))
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown} for a {kind!r} disturbance; "
                         f"expected any of {allowed}")
    return cls(params, **kw)
