"""When a flight is lost: the rules both the controller process (online, once per control
tick) and the report (offline, over the logged time series) apply, so that both give the
same answer from the same numbers.

A `LossMonitor` is fed what the controller saw each tick, in the paper's frame (z up):
time (s), position (m), velocity (m/s), ZYX Euler angles (rad) and the reference position
(m). The first tick one rule holds it returns a loss record, `{"reason", "t_s", "detail"}`,
and keeps returning it. The rules, in the order they are tried:

- **crash**: ground contact (the lowest foot within `contact_margin_m` of the terrain)
  while descending faster than `crash_descent_m_s` or tilted beyond `crash_tilt_deg`
  (upside down on the ground included). A vehicle resting on the ground is not a crash.
- **flip**: tilt beyond 90 deg for `flip_s` in all, with no `flip_s` upright between
  (a tumble that passes through upright every half turn is caught too).
- **flyaway**: the position error beyond `flyaway_error_m` for `flyaway_s` without a
  break, and not shrinking at that tick (an overshoot on its way back is waited for). It
  counts once the vehicle has been within the bound (or drifted a bound further than it
  started): a take-off towards a distant reference is not a flyaway.

The link's own envelope (`fosmc_link.protocol.envelope`) gives the fourth reason,
"envelope", in the same record form (`envelope_loss`).

Pure floats: a few comparisons and two cosines per tick in flight; the ground's geometry
costs more only within an arm's length of it.
"""

from __future__ import annotations

import math
from typing import Any

from fosmc_link.protocol.envelope import implausibility, plausible

#: a touchdown faster than this is a crash: twice PX4's default landing speed
#: (MPC_LAND_SPEED, 0.7 m/s), what a free fall from 11 cm reaches
CRASH_DESCENT_M_S = 1.5
#: tilted beyond this with a foot on the ground, the rotors strike it
CRASH_TILT_DEG = 45.0
#: a foot this close to the terrain is in contact. One 4 ms tick at 12 m/s (a fall from
#: 7 m) is 4.8 cm: the monitor sees the impact speed before the feet's springs take it
CONTACT_MARGIN_M = 0.05
#: beyond 90 deg of tilt the thrust points down; a deliberate flip at 1000 deg/s spends
#: 0.18 s past 90 deg, a vehicle that stays there 0.2 s is falling
FLIP_S = 0.2
#: the position error of a flyaway and how long it lasts: ten times the tracking error
#: the shipped missions expect at most (0.2 m), for longer than any recovery they allow
FLYAWAY_ERROR_M = 2.0
FLYAWAY_S = 2.0
#: the settings a monitor takes from a mission (its [loss] table and the world's ground)
SETTINGS = ("flyaway_error_m", "flyaway_s", "flip_s", "crash_descent_m_s", "crash_tilt_deg",
            "contact_margin_m", "ground_z_m", "contact_below_cg_m", "arm_m")
_EPS_S = 1e-9  # durations are differences of tick times: no tick lost to rounding


def loss_record(reason: str, t_s: float, detail: str) -> dict[str, Any]:
    """summary.json's "vehicle_lost": why, when (s of sim time) and what was seen."""
    return {"reason": reason, "t_s": t_s, "detail": detail}


def loss_line(record: dict[str, Any]) -> str:
    """The failure line of a lost vehicle: `vehicle lost: <reason> at t = <t> s (<detail>)`."""
    return (f"vehicle lost: {record['reason']} at t = {record['t_s']:.3f} s "
            f"({record['detail']})")


def envelope_loss(time_usec: int, pos, vel, quat, rates) -> dict[str, Any] | None:
    """The loss record of a state the link's envelope refuses (None for a plausible one,
    at `plausible`'s cost)."""
    if plausible(pos, vel, quat, rates):
        return None
    return loss_record("envelope", time_usec * 1e-6, implausibility(pos, vel, quat, rates))


def _tilt_deg(cos_tilt: float) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt))))


class LossMonitor:
    """The rules above, fed once per control tick (`update`). `ground_z_m` is the terrain's
    height in the paper's frame (z up, -terrain_below_home_m); None: no ground known, no
    crash rule. `contact_below_cg_m` and `arm_m` place the four feet (under the rotors,
    as sitl/aircraft.py builds them)."""

    def __init__(self, *, flyaway_error_m: float = FLYAWAY_ERROR_M,
                 flyaway_s: float = FLYAWAY_S, flip_s: float = FLIP_S,
                 crash_descent_m_s: float = CRASH_DESCENT_M_S,
                 crash_tilt_deg: float = CRASH_TILT_DEG,
                 contact_margin_m: float = CONTACT_MARGIN_M, ground_z_m: float | None = None,
                 contact_below_cg_m: float = 0.0, arm_m: float = 0.0) -> None:
        for name, v in (("flyaway_error_m", flyaway_error_m), ("flyaway_s", flyaway_s),
                        ("flip_s", flip_s), ("crash_descent_m_s", crash_descent_m_s),
                        ("contact_margin_m", contact_margin_m),
                        ("contact_below_cg_m", contact_below_cg_m), ("arm_m", arm_m)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"loss monitor: {name} must be a finite number >= 0, got {v!r}")
        if ground_z_m is not None and not (isinstance(ground_z_m, (int, float))
                                           and math.isfinite(ground_z_m)):
            raise ValueError(f"loss monitor: ground_z_m must be a finite number or None, got "
                             f"{ground_z_m!r}")
        if not (isinstance(crash_tilt_deg, (int, float)) and 0 < crash_tilt_deg <= 90):
            raise ValueError(f"loss monitor: crash_tilt_deg must be in (0, 90], got "
                             f"{crash_tilt_deg!r}")
        self.flyaway_error_m, self.flyaway_s, self.flip_s = flyaway_error_m, flyaway_s, flip_s
        self.crash_descent_m_s, self.crash_tilt_deg = crash_descent_m_s, crash_tilt_deg
        self.contact_margin_m, self.ground_z_m = contact_margin_m, ground_z_m
        self.contact_below_cg_m, self.arm_m = contact_below_cg_m, arm_m
        self._flyaway_sq = flyaway_error_m * flyaway_error_m
        self._cos_crash = math.cos(math.radians(crash_tilt_deg))
        # no foot is ever deeper below the CG than arm + contact: above that, no contact
        self._near_ground_z_m = -math.inf if ground_z_m is None else \
            ground_z_m + arm_m + contact_below_cg_m + contact_margin_m
        self.reset()

    def reset(self) -> None:
        self.lost: dict[str, Any] | None = None
        self._t_prev: float | None = None
        self._inverted_s = 0.0
        self._upright_since: float | None = None
        self._armed = False
        self._start_error_m: float | None = None
        self._beyond_since: float | None = None
        self._error_sq_prev = math.inf

    def settings(self) -> dict[str, Any]:
        """The keyword arguments that build this monitor again."""
        return {k: getattr(self, k) for k in SETTINGS}

    def update(self, t_s: float, position_m, velocity_m_s, euler_rad,
               ref_position_m) -> dict[str, Any] | None:
        """The loss record once a rule holds (the same record on every later call), else
        None. Paper frame: z up; Euler angles ZYX (roll, pitch, yaw)."""
        if self.lost is not None:
            return self.lost
        x, y, z = position_m
        phi, theta = euler_rad[0], euler_rad[1]
        cos_tilt = math.cos(phi) * math.cos(theta)
        xr, yr, zr = ref_position_m
        dx, dy, dz = x - xr, y - yr, z - zr
        error_sq = dx * dx + dy * dy + dz * dz
        lost = None
        # each rule's method only near its event: in flight, the comparisons alone
        if z <= self._near_ground_z_m:
            lost = self._crash(t_s, z, velocity_m_s[2], phi, theta, cos_tilt)
        if lost is None and (cos_tilt < 0.0 or self._inverted_s):
            lost = self._flip(t_s, cos_tilt)
        if lost is None:
            if self._armed and error_sq <= self._flyaway_sq:
                self._beyond_since = None
            else:
                lost = self._flyaway(t_s, error_sq)
        self._t_prev = t_s
        self._error_sq_prev = error_sq
        self.lost = lost
        return lost

    def _crash(self, t_s: float, z: float, vz: float, phi: float, theta: float,
               cos_tilt: float) -> dict[str, Any] | None:
        # the lowest of the feet at (+-arm, 0, -c) and (0, +-arm, -c) in the body frame
        s_th, c_th = math.sin(theta), math.cos(theta)
        depth_m = self.arm_m * max(abs(s_th), abs(c_th * math.sin(phi))) + \
            self.contact_below_cg_m * cos_tilt
        clearance_m = z - self.ground_z_m - depth_m  # type: ignore[operator]
        if clearance_m > self.contact_margin_m:
            return None
        tilt = _tilt_deg(cos_tilt)
        if -vz > self.crash_descent_m_s:
            return loss_record("crash", t_s, f"hit the ground descending at {-vz:.2f} m/s, "
                               f"beyond {self.crash_descent_m_s:g} m/s; tilt {tilt:.0f} deg")
        if cos_tilt < self._cos_crash:
            how = "upside down" if cos_tilt < 0.0 else "tipped over"
            return loss_record("crash", t_s, f"{how} on the ground: tilt {tilt:.0f} deg, "
                               f"beyond {self.crash_tilt_deg:g} deg")
        return None

    def _flip(self, t_s: float, cos_tilt: float) -> dict[str, Any] | None:
        if cos_tilt < 0.0:  # tilt beyond 90 deg: the time since the last tick counts
            self._upright_since = None
            if self._t_prev is not None:
                self._inverted_s += t_s - self._t_prev
            if self._inverted_s >= self.flip_s - _EPS_S:
                return loss_record("flip", t_s, f"tilt {_tilt_deg(cos_tilt):.0f} deg; beyond "
                                   f"90 deg for {self._inverted_s:.3g} s, limit "
                                   f"{self.flip_s:g} s")
        elif self._inverted_s:
            if self._upright_since is None:
                self._upright_since = t_s
            elif t_s - self._upright_since >= self.flip_s - _EPS_S:  # recovered
                self._inverted_s = 0.0
        return None

    def _flyaway(self, t_s: float, error_sq: float) -> dict[str, Any] | None:
        if not self._armed:
            error = math.sqrt(error_sq)
            if self._start_error_m is None:
                self._start_error_m = error
            self._armed = error <= self.flyaway_error_m or \
                error > self._start_error_m + self.flyaway_error_m
            if not self._armed:
                return None
        if error_sq <= self._flyaway_sq:
            self._beyond_since = None
            return None
        if self._beyond_since is None:
            self._beyond_since = t_s
        if t_s - self._beyond_since >= self.flyaway_s - _EPS_S and \
                error_sq >= self._error_sq_prev:  # not on its way back
            return loss_record("flyaway", t_s, f"position error {math.sqrt(error_sq):.3g} m, "
                               f"beyond {self.flyaway_error_m:g} m for "
                               f"{t_s - self._beyond_since:.3g} s and not shrinking")
        return None


def monitor_from_config(settings: Any, where: str) -> LossMonitor | None:
    """The monitor of a process's configuration: None for None (no monitor), else a
    table of `SETTINGS`; ValueError naming `where` and the key otherwise."""
    if settings is None:
        return None
    if not isinstance(settings, dict):
        raise ValueError(f"{where}: 'loss' must be a table or null, got {settings!r}")
    unknown = sorted(set(settings) - set(SETTINGS))
    if unknown:
        raise ValueError(f"{where}: loss key '{unknown[0]}' is unknown; it takes {SETTINGS}")
    try:
        return LossMonitor(**settings)
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None
