"""The simulated vehicle between two control ticks: plant, faults, disturbance, wind.

The SITL bridge and the in-process runner both advance the vehicle through
`SimulatedVehicle.advance`, so a flight over MAVLink and a flight in one process
see the same physics step for step (and can be compared to 1e-9 m).

`truth_fields` is what the bridge puts on the wire for the controller: the
ground-truth state rounded to float32, as LOCAL_POSITION_NED and
ATTITUDE_QUATERNION carry it. The in-process runner hands the controller the
same rounded values.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fosmc_link.link import StateSample
from sitl.aircraft import AircraftParams
from sitl.disturbances import Disturbance, NoDisturbance
from sitl.faults import Fault, FaultInjector, FaultResult
from sitl.plant import HomePosition, InitialState, JsbsimQuad, PlantState

_FLOAT32_X13 = struct.Struct("<13f")


def truth_fields(state: PlantState) -> StateSample:
    """Round to float32 exactly as packing the MAVLink fields does (IEEE round to nearest)."""
    v = _FLOAT32_X13.unpack(_FLOAT32_X13.pack(
        *state.position_ned_m.tolist(), *state.velocity_ned_m_s.tolist(),
        *state.quaternion_wxyz.tolist(), *state.body_rate_frd_rad_s.tolist()))
    return StateSample(round(state.t_s * 1e6), v[0:3], v[3:6], v[6:10],  # type: ignore[arg-type]
                       v[10:13])  # type: ignore[arg-type]


@dataclass(frozen=True, slots=True)
class TickRecord:
    """What happened over one control period (values at its first physics step)."""

    t_s: float
    motor_cmd_in: np.ndarray
    fault: FaultResult
    disturbance_paper_accel: np.ndarray  # (6,) the truth of d_x..d_psi


class SimulatedVehicle:
    def __init__(
        self,
        params: AircraftParams | None = None,
        *,
        physics_dt_s: float = 0.001,
        faults: Sequence[Fault] = (),
        disturbance: Disturbance | None = None,
        wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
        turbulence: tuple[str, float, int] = ("none", 0.0, 0),
        seed: int = 0,
        initial: InitialState = InitialState(),
        home: HomePosition = HomePosition(),
        terrain_below_home_m: float = 0.0,
    ) -> None:
        self.plant = JsbsimQuad(params, dt_s=physics_dt_s, home=home,
                                terrain_below_home_m=terrain_below_home_m, initial=initial)
        self.params = self.plant.params
        self.faults = FaultInjector(self.params, faults)
        self.disturbance = disturbance if disturbance is not None else NoDisturbance()
        self.plant.set_wind(np.asarray(wind_ned_m_s, dtype=float))
        self.plant.set_random_seed(seed)
        kind, speed, severity = turbulence
        self.plant.set_turbulence(kind, speed, severity)
        self._last_dist: object = None  # the disturbance sample last written to the plant

    @property
    def t_s(self) -> float:
        return self.plant.t_s

    def state(self) -> PlantState:
        return self.plant.state()

    def advance(self, motor_cmd: np.ndarray, n_steps: int) -> TickRecord:
        """Hold `motor_cmd` (before faults) for `n_steps` physics steps.

        Faults and the disturbance are evaluated at every physics step, except when
        they cannot change within the tick (then the first step's values are reused:
        the same numbers, computed once)."""
        plant = self.plant
        t0 = plant.t_s
        t1 = t0 + n_steps * plant.dt_s
        faults_static = self.faults.static_between(t0, t1)
        static = getattr(self.disturbance, "static_between", None)
        dist_static = static is not None and static(t0, t1)
        fault = self.faults.apply(t0, motor_cmd)
        dist = self.disturbance.evaluate(t0)
        first = TickRecord(t_s=t0, motor_cmd_in=np.asarray(motor_cmd, dtype=float),
                           fault=fault, disturbance_paper_accel=dist.paper_accel)
        if dist is not self._last_dist:
            plant.set_disturbance_values(dist.force_ned_n, dist.moment_frd_n_m)
            self._last_dist = dist
        plant.step(fault.motor_cmd)
        # disturbances that offer it give their later steps as six floats (no arrays)
        values_at = None if dist_static else getattr(self.disturbance, "sim_values", None)
        for _ in range(1, n_steps):
            t = plant.t_s
            if not faults_static:
                fault = self.faults.apply(t, motor_cmd)
            if not dist_static:
                if values_at is not None:
                    plant.set_disturbance_floats(values_at(t))
                    self._last_dist = None
                else:
                    dist = self.disturbance.evaluate(t)
                    if dist is not self._last_dist:
                        plant.set_disturbance_values(dist.force_ned_n, dist.moment_frd_n_m)
                        self._last_dist = dist
            # a static fault gives the same command all tick: the plant holds it (step(None))
            plant.step(None if faults_static else fault.motor_cmd)
        return first

    def close(self) -> None:
        self.plant.close()
