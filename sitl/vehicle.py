"""The simulated vehicle between two control ticks: plant, faults, disturbance, wind and
turbulence (sitl.turbulence's, added to the wind JSBSim sees at every physics step).

The SITL bridge and the in-process runner both advance the vehicle through
`SimulatedVehicle.run_tick`, so a flight over MAVLink and a flight in one process
see the same physics step for step (and can be compared to 1e-9 m). What a tick did
is floats (`tick_values`, which the bridge logs); the in-process runner gets the same
numbers as a record (`advance`, `tick_record`).

`truth_fields` is what the bridge puts on the wire for the controller: the
ground-truth state rounded to float32, as ODOMETRY carries it. The in-process
runner hands the controller the same rounded values.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from fosmc_link.protocol.state import StateSample
from sitl.aircraft import AircraftParams
from sitl.disturbances import Disturbance, NoDisturbance
from sitl.fault_injector import FaultInjector, applied_values
from sitl.faults import Fault
from sitl.plant import HomePosition, InitialState, JsbsimQuad
from sitl.state import PlantState, read_only_vector
from sitl.turbulence import DrydenTurbulence, TurbulenceSettings

_FLOAT32_X13 = struct.Struct("<13f")


def truth_fields(state: PlantState) -> StateSample:
    """Round to float32 exactly as packing ODOMETRY's fields does (IEEE round to nearest)."""
    return wire_sample(state.t_s, *state.position_ned_m.tolist(),
                       *state.velocity_ned_m_s.tolist(), *state.quaternion_wxyz.tolist(),
                       *state.body_rate_frd_rad_s.tolist())


def wire_sample(t_s: float, *values: float) -> StateSample:
    """The StateSample of a state's 13 floats (position NED, velocity NED, quaternion w-x-y-z,
    body rates FRD) at `t_s`, rounded to float32 as ODOMETRY carries them: the record of
    `wire_floats`."""
    v = wire_floats(t_s, *values)
    return StateSample(v[0], v[1:4], v[4:7], v[7:11], v[11:14])  # type: ignore[arg-type]


def wire_floats(t_s: float, *values: float) -> tuple:
    """`wire_sample`'s numbers as one flat tuple: the time (us), then the 13 floats rounded to
    float32 as packing ODOMETRY's fields rounds them (IEEE round to nearest)."""
    return (round(t_s * 1e6), *_FLOAT32_X13.unpack(_FLOAT32_X13.pack(*values)))


class FaultResult(NamedTuple):
    """What the faults delivered over a tick. Arrays are read-only."""

    motor_cmd: np.ndarray  # (4,) after faults, each in [0, 1]
    fault_u: np.ndarray  # (4,) f_1..f_4 of Eq. 9-10 (N, N*m), paper frame
    active: tuple[str, ...]  # labels of the active faults
    clipped: bool  # a fault asked for more than the motors can give (or < 0)


class TickRecord(NamedTuple):
    """What happened over one control period (values at its first physics step). A
    NamedTuple: immutable, and a third of a frozen dataclass's construction cost."""

    t_s: float
    motor_cmd_in: np.ndarray
    fault: FaultResult
    disturbance_paper_accel: np.ndarray  # (6,) the truth of d_x..d_psi


def tick_record(t_s: float, motor_cmd_in: object, values: tuple) -> TickRecord:
    """The record of a tick from `SimulatedVehicle.tick_values`' floats (read-only views of
    one buffer), with the tick's start `t_s` and the command held over it."""
    cmd, fault_u, dist, clipped, labels = values
    a = read_only_vector(*cmd, *fault_u, *dist)
    return TickRecord(t_s, np.asarray(motor_cmd_in, dtype=float),
                      FaultResult(a[0:4], a[4:8], labels, clipped), a[8:14])


class SimulatedVehicle:
    def __init__(
        self,
        params: AircraftParams | None = None,
        *,
        physics_dt_s: float = 0.001,
        faults: Sequence[Fault] = (),
        disturbance: Disturbance | None = None,
        wind_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0),
        turbulence: TurbulenceSettings | None = None,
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
        self.turbulence = turbulence = turbulence or TurbulenceSettings()
        if turbulence.kind == "dryden":  # the mean wind's, added at every physics step
            self.plant.set_turbulence("none", 0.0, turbulence.severity)
            self.plant.set_gusts(DrydenTurbulence(
                wind_ned_m_s, turbulence.wind_at_20ft_m_s, turbulence.altitude_m,
                physics_dt_s, seed))
        else:  # JSBSim's own, or none
            self.plant.set_turbulence(turbulence.kind, turbulence.wind_at_20ft_m_s,
                                      turbulence.severity)
        # prepare_tick's (first physics step, six disturbance floats per step)
        self._prepared: tuple[int, list[tuple[float, ...]]] | None = None

    @property
    def t_s(self) -> float:
        return self.plant.t_s

    def state(self) -> PlantState:
        return self.plant.state()

    def truth_sample(self) -> StateSample:
        """`truth_fields(self.state())` from the plant's 13 truth floats, without the record."""
        plant = self.plant
        n, e, d, qw, qx, qy, qz, vn, ve, vd, p, q, r = plant.truth()
        return wire_sample(plant.t_s, n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r)

    def wire_values(self) -> tuple:
        """`truth_sample`'s numbers as one flat tuple (`wire_floats`), without the sample's
        tuples: the in-process runner's tick."""
        plant = self.plant
        n, e, d, qw, qx, qy, qz, vn, ve, vd, p, q, r = plant.truth()
        return wire_floats(plant.t_s, n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r)

    def advance(self, motor_cmd: np.ndarray, n_steps: int) -> TickRecord:
        """Hold `motor_cmd` (before faults) for `n_steps` physics steps; the tick's record."""
        self.run_tick(motor_cmd, n_steps)
        t0, cmd_in, _ = self._tick
        return tick_record(t0, cmd_in, self.tick_values())

    def run_tick(self, motor_cmd: object, n_steps: int) -> None:
        """Hold `motor_cmd` (before faults) for `n_steps` physics steps; `tick_values` gives
        what the tick did afterwards, so the bridge can send the new state first.

        Faults and the disturbance are evaluated at every physics step, except when
        they cannot change within the tick (then the first step's values are reused:
        the same numbers, computed once); a fault that cannot change makes the tick one
        `JsbsimQuad.run_disturbed` call."""
        plant, faults, disturbance = self.plant, self.faults, self.disturbance
        t0 = plant.t_s
        t1 = t0 + n_steps * plant.dt_s
        faults_static = faults.static_between(t0, t1)
        # the disturbance's six floats per step, if prepare_tick computed them for this tick
        prepared, self._prepared = self._prepared, None
        ahead = prepared[1] if prepared is not None and prepared[0] == plant.steps \
            and len(prepared[1]) == n_steps else None
        values = faults.checked(motor_cmd)
        if faults_static:  # one command all tick: one plant call
            fault = faults.apply(t0, values)
            self._tick = (t0, motor_cmd, fault)
            plant.run_disturbed(fault[0], ahead if ahead is not None
                                else self._disturbance_steps(plant.steps, n_steps, t1))
            return
        values_at = disturbance.sim_values
        for k in range(n_steps):
            t = plant.t_s
            fault = faults.apply(t, values)
            if k == 0:
                self._tick = (t0, motor_cmd, fault)
            plant.set_disturbance_floats(ahead[k] if ahead is not None else values_at(t))
            plant.step_checked(fault[0])  # the fault path gives checked floats in [0, 1]

    def _disturbance_steps(self, first: int, n_steps: int,
                           t1: float) -> list[tuple[float, ...]]:
        """The disturbance's six floats for each of `n_steps` physics steps from step `first`
        (one evaluation when it cannot change before `t1`)."""
        disturbance, dt = self.disturbance, self.plant.dt_s
        static = getattr(disturbance, "static_between", None)  # optional for a Disturbance
        if static is not None and static(first * dt, t1):
            return [disturbance.sim_values(first * dt)] * n_steps
        return disturbance.sim_steps(first, n_steps, dt)

    def prepare_tick(self, n_steps: int) -> None:
        """Evaluate the disturbance for the next `run_tick` of `n_steps` now: the bridge calls
        this after its send, while the controller works, which takes the evaluations off the
        critical path. The values are those run_tick would compute, at the same
        times; a run_tick that starts elsewhere ignores them."""
        first = self.plant.steps
        self._prepared = (first, self.disturbance.sim_steps(first, n_steps, self.plant.dt_s))

    def tick_values(self) -> tuple:
        """What the last `run_tick` did, in floats (values at its first physics step): (motor
        command after faults, f_1..f_4 of Eq. 9-10 (N, N*m), the disturbance's paper_accel
        (m/s^2, rad/s^2), clipped, active fault labels)."""
        t0, _, fault = self._tick
        cmd, fault_u, clipped, labels = applied_values(fault)
        return cmd, fault_u, self.disturbance.paper_values(t0), clipped, labels

    def close(self) -> None:
        self.plant.close()
