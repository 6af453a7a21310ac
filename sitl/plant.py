"""The JSBSim plant: the Table 1 quadrotor stepped at a fixed dt.

Frames: position and velocity in the local NED frame of the home point, attitude
as FRD body axes relative to NED (ZYX Euler and a w-x-y-z quaternion), body rates
in FRD. All SI. The paper's z-up frame never appears here (docs/frames.md).

JSBSim is loaded by `sitl.fdm` (silent, Adams-Bashforth 2, the planet that gives Table
1's g at home). Commands set before `run()` k move the state from `run()` k+1 on,
because JSBSim propagates before it evaluates the forces.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.aircraft import FT_M, AircraftParams, load_params
from sitl.fdm import EXTRA_PROPERTIES, TRUTH_PROPERTIES, WRITTEN_PROPERTIES, load_fdm
from sitl.kinematics import kinematics_floats
from sitl.state import PlantState, plant_state_from_values
from sitl.turbulence import GustSource, jsbsim_properties

_M_TO_FT = 1.0 / FT_M


class PlantInputError(ValueError):
    """A motor command or disturbance the plant refuses (NaN, inf, wrong shape)."""


@dataclass(frozen=True, slots=True)
class HomePosition:
    """Origin of the local NED frame. Default: PX4's SITL home (Zurich)."""

    latitude_deg: float = 47.397742
    longitude_deg: float = 8.545594
    altitude_m: float = 488.0


@dataclass(frozen=True, slots=True)
class InitialState:
    """Where the vehicle starts. `on_ground` places it resting on its feet at the
    horizontal position given, ignoring the down coordinate."""

    position_ned_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_ned_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    euler_frd_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    body_rate_frd_rad_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: motor commands held at start; None = hover thrust in the air, 0 on the ground
    motor_cmd: tuple[float, float, float, float] | None = None
    on_ground: bool = False


@dataclass(slots=True)
class InputCounters:
    """Commands the plant clamped to [0, 1] (it never uses a value outside)."""

    clamped_commands: int = 0


class JsbsimQuad:
    """The quadrotor in JSBSim.

    `step(motor_cmd)` takes four normalised commands u in [0, 1] (rotor 1 front,
    2 right, 3 rear, 4 left; Omega_i = u_i * omega_max). A NaN or infinite command
    raises `PlantInputError` before anything changes; finite values outside [0, 1]
    are clamped and counted in `counters`: a controller asking for 1.02 is normal
    saturation, not an error.
    """

    def __init__(
        self,
        params: AircraftParams | None = None,
        *,
        dt_s: float = 0.001,
        home: HomePosition = HomePosition(),
        terrain_below_home_m: float = 0.0,
        initial: InitialState = InitialState(),
    ) -> None:
        if not (math.isfinite(dt_s) and 0 < dt_s <= 0.05):
            raise ValueError(f"dt_s must be in (0, 0.05] s, got {dt_s!r}")
        if not (math.isfinite(terrain_below_home_m) and terrain_below_home_m >= 0):
            raise ValueError(f"terrain_below_home_m must be >= 0, got {terrain_below_home_m!r}")
        default = load_params()
        self.params = params if params is not None else default
        self.dt_s = float(dt_s)
        self.home = home
        self.terrain_below_home_m = float(terrain_below_home_m)
        self.counters = InputCounters()
        fdm, self.aircraft_file = load_fdm(self.params, home.altitude_m, self.dt_s,
                                           rendered=self.params != default)
        self._fdm = fdm
        pm = fdm.get_property_manager()

        def node(path: str):  # noqa: ANN202 - jsbsim's node type
            n = pm.get_node(path)
            if n is None:
                raise RuntimeError(f"JSBSim property {path} missing from {self.aircraft_file}")
            return n

        self._cmd_nodes = [node(f"fcs/motor-cmd-norm[{i}]") for i in range(4)]
        self._disturbance_nodes = tuple(
            [node(f"disturbance/force-{a}-n") for a in ("north", "east", "down")]
            + [node(f"disturbance/moment-{a}-n_m") for a in ("roll", "pitch", "yaw")])
        self._truth_reads = tuple(node(p).get_double_value for p in TRUTH_PROPERTIES)
        self._extra_reads = tuple(node(p).get_double_value for p in EXTRA_PROPERTIES)
        self._gust_nodes = [node(f"atmosphere/gust-{a}-fps") for a in ("north", "east", "down")]
        self._gusts: GustSource | None = None
        for name in WRITTEN_PROPERTIES:
            node(name)  # JSBSim creates a misspelt property silently: fail here instead
        self._last_cmd: list[float] = [0.0] * 4
        tau = self.params.motor_time_constant_s
        # exact zero-order-hold discretisation of du/dt = (u_cmd - u) / tau
        self._lag_alpha = 1.0 - math.exp(-self.dt_s / tau) if tau > 0 else None
        self._lagged: list[float] = [0.0] * 4
        self.reset(initial)

    def reset(self, initial: InitialState = InitialState()) -> PlantState:
        """Put the vehicle at `initial` with time 0 and return its state."""
        p = self.params
        fdm = self._fdm
        fdm["position/terrain-elevation-asl-ft"] = (
            self.home.altitude_m - self.terrain_below_home_m
        ) / FT_M
        n, e, d = (float(v) for v in initial.position_ned_m)
        if initial.on_ground:
            static_compression = p.hover_thrust_n / 4.0 / p.contact_spring_n_m
            d = self.terrain_below_home_m - p.contact_below_cg_m + static_compression
        self._r_home_m = 6_371_000.0 + self.home.altitude_m
        self._lat0 = math.radians(self.home.latitude_deg)
        self._lon0 = math.radians(self.home.longitude_deg)
        self._cos_lat0 = math.cos(self._lat0)
        fdm["ic/lat-geod-rad"] = self._lat0 + n / self._r_home_m
        fdm["ic/long-gc-rad"] = self._lon0 + e / (self._r_home_m * self._cos_lat0)
        fdm["ic/h-sl-ft"] = (self.home.altitude_m - d) / FT_M
        roll, pitch, yaw = initial.euler_frd_rad
        fdm["ic/phi-rad"] = roll
        fdm["ic/theta-rad"] = pitch
        fdm["ic/psi-true-rad"] = yaw
        vn, ve, vd = initial.velocity_ned_m_s
        fdm["ic/vn-fps"] = vn / FT_M
        fdm["ic/ve-fps"] = ve / FT_M
        fdm["ic/vd-fps"] = vd / FT_M
        pr, qr, rr = initial.body_rate_frd_rad_s
        fdm["ic/p-rad_sec"] = pr
        fdm["ic/q-rad_sec"] = qr
        fdm["ic/r-rad_sec"] = rr
        if initial.motor_cmd is not None:
            cmd = initial.motor_cmd
        elif initial.on_ground:
            cmd = (0.0,) * 4
        else:
            cmd = (p.hover_command,) * 4
        self.set_disturbance(np.zeros(3), np.zeros(3))
        self._apply(cmd)  # before run_ic, or step 1 falls freely
        self._lagged = list(self._last_cmd)  # motors start in equilibrium with the command
        self._write(self._lagged)
        if not fdm.run_ic():
            raise RuntimeError("JSBSim run_ic failed")
        self._steps = 0
        self._kinematics_cache: tuple[int, tuple[float, ...]] = (-1, ())
        if self._gusts is not None:
            self._gusts.restart()
        return self.state()

    # -- inputs ---------------------------------------------------------------
    def _apply(self, cmd: object) -> None:
        # Pure-Python checks: for four values they cost a third of numpy's.
        values = cmd.tolist() if isinstance(cmd, np.ndarray) else list(cmd)  # type: ignore[call-overload]
        if len(values) != 4 or not all(isinstance(v, (int, float)) for v in values):
            raise PlantInputError(f"motor_cmd must be 4 numbers, got {values!r}")
        clamped = False
        for i, v in enumerate(values):
            if not math.isfinite(v):
                raise PlantInputError(f"motor_cmd must be finite, got {values}")
            if v < 0.0 or v > 1.0:
                values[i] = 0.0 if v < 0.0 else 1.0
                clamped = True
        if clamped:
            self.counters.clamped_commands += 1
        self._hold(values)

    def _hold(self, values: list[float]) -> None:
        """Make checked `values` the command (through the motor lag, if any)."""
        self._last_cmd = values
        if self._lag_alpha is None:
            self._write(values)

    def _write(self, values: list[float]) -> None:
        n0, n1, n2, n3 = self._cmd_nodes
        n0.set_double_value(values[0])
        n1.set_double_value(values[1])
        n2.set_double_value(values[2])
        n3.set_double_value(values[3])

    def set_disturbance(self, force_ned_n: np.ndarray, moment_frd_n_m: np.ndarray) -> None:
        """External force at the CG (NED, N) and moment (FRD body axes, N*m), held until changed."""
        f = np.asarray(force_ned_n, dtype=float)
        m = np.asarray(moment_frd_n_m, dtype=float)
        if f.shape != (3,) or m.shape != (3,):
            raise PlantInputError("disturbance force and moment must have 3 values each")
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(m))):
            raise PlantInputError(f"disturbance must be finite, got {f.tolist()} {m.tolist()}")
        self.set_disturbance_floats((*f.tolist(), *m.tolist()))

    def set_disturbance_floats(self, values: tuple[float, ...]) -> None:
        """Force NED (N) then moment FRD (N*m) as six checked floats (per physics step)."""
        fn, fe, fd, mr, mp, my = values
        n0, n1, n2, n3, n4, n5 = self._disturbance_nodes
        n0.set_double_value(fn)
        n1.set_double_value(fe)
        n2.set_double_value(fd)
        n3.set_double_value(mr)
        n4.set_double_value(mp)
        n5.set_double_value(my)

    def set_wind(self, wind_ned_m_s: np.ndarray) -> None:
        """Steady wind (the air's velocity over ground, NED, m/s)."""
        w = np.asarray(wind_ned_m_s, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)):
            raise PlantInputError(f"wind must be 3 finite values, got {w!r}")
        fdm = self._fdm
        fdm["atmosphere/wind-north-fps"] = w[0] / FT_M
        fdm["atmosphere/wind-east-fps"] = w[1] / FT_M
        fdm["atmosphere/wind-down-fps"] = w[2] / FT_M

    def set_gusts(self, source: GustSource | None) -> None:
        """Add `source`'s gusts to the mean wind, one value before each physics step (the
        process's value at that step's start), from the next step on; None: no gusts. A
        reset restarts the source."""
        self._gusts = source
        for n in self._gust_nodes if source is None else ():
            n.set_double_value(0.0)

    def set_turbulence(self, kind: str, wind_at_20ft_m_s: float = 0.0, severity: int = 3) -> None:
        """JSBSim's own turbulence ('none', 'jsbsim-dryden', 'jsbsim-tustin'; `severity`: its
        index 1..7), whose gusts scale with the airspeed: none in hover (`set_gusts`)."""
        try:
            properties = jsbsim_properties(kind, wind_at_20ft_m_s, severity)
        except ValueError as exc:
            raise PlantInputError(str(exc)) from None
        for name, value in properties.items():
            self._fdm[name] = value

    # -- stepping -------------------------------------------------------------
    def step(self, motor_cmd: np.ndarray | list[float] | None = None) -> None:
        """Advance one dt with `motor_cmd` (held from the last call when None)."""
        if motor_cmd is not None:
            self._apply(motor_cmd)
        if self._lag_alpha is not None:
            self._advance_lag()
        if self._gusts is not None:
            for node, gust in zip(self._gust_nodes, self._gusts.take(1)[0], strict=True):
                node.set_double_value(gust * _M_TO_FT)
        self._fdm.run()
        self._steps += 1

    def _advance_lag(self) -> None:
        """One step of the motor lag toward the held command, written to the plant."""
        a, lagged = self._lag_alpha, self._lagged
        for i, target in enumerate(self._last_cmd):
            lagged[i] += a * (target - lagged[i])
        self._write(lagged)

    def run_disturbed(self, motor_cmd: list[float],
                      disturbance: list[tuple[float, ...]]) -> None:
        """One step per entry of `disturbance` (six floats each, as set_disturbance_floats
        takes them, set before its step), holding `motor_cmd` (four floats already checked
        to be in [0, 1]): `step_checked` then `step(None)`s, in one call. The bridge's tick:
        the same physics, without a method call and its lookups per step."""
        self._hold(motor_cmd)
        if self._gusts is not None:
            self._run_gusty(disturbance)
            return
        n0, n1, n2, n3, n4, n5 = self._disturbance_nodes
        run = self._fdm.run
        lagged = self._lag_alpha is not None
        for fn, fe, fd, mr, mp, my in disturbance:
            # set_disturbance_floats written out: a call per step is what this saves
            n0.set_double_value(fn)
            n1.set_double_value(fe)
            n2.set_double_value(fd)
            n3.set_double_value(mr)
            n4.set_double_value(mp)
            n5.set_double_value(my)
            if lagged:
                self._advance_lag()
            run()
            self._steps += 1

    def _run_gusty(self, disturbance: list[tuple[float, ...]]) -> None:
        """`run_disturbed`'s steps with a gust (m/s, NED) written before each: a loop of its
        own, so that the windless one pays nothing for it."""
        gusts = self._gusts.take(len(disturbance))  # type: ignore[union-attr]
        n0, n1, n2, n3, n4, n5 = self._disturbance_nodes
        g0, g1, g2 = self._gust_nodes
        run, k = self._fdm.run, _M_TO_FT
        lagged = self._lag_alpha is not None
        for (fn, fe, fd, mr, mp, my), (gn, ge, gd) in zip(disturbance, gusts, strict=True):
            n0.set_double_value(fn)
            n1.set_double_value(fe)
            n2.set_double_value(fd)
            n3.set_double_value(mr)
            n4.set_double_value(mp)
            n5.set_double_value(my)
            g0.set_double_value(gn * k)
            g1.set_double_value(ge * k)
            g2.set_double_value(gd * k)
            if lagged:
                self._advance_lag()
            run()
            self._steps += 1

    def step_checked(self, motor_cmd: list[float]) -> None:
        """`step` for four floats already checked to be in [0, 1] (what the fault path of
        `sitl.vehicle` gives): the same step without the checks."""
        self._hold(motor_cmd)
        self.step(None)

    @property
    def t_s(self) -> float:
        """Simulation time as steps * dt (JSBSim's own sum of dt drifts by 1e-13 s)."""
        return self._steps * self.dt_s

    @property
    def steps(self) -> int:
        """Physics steps taken since the last reset (t_s = steps * dt_s)."""
        return self._steps

    def set_random_seed(self, seed: int) -> None:
        """Seed JSBSim's turbulence generator (same seed, same gusts)."""
        self._fdm["atmosphere/randomseed"] = int(seed)

    @property
    def motor_cmd(self) -> np.ndarray:
        return np.array(self._last_cmd)

    def _kinematics(self) -> tuple[float, ...]:
        """Position NED, quaternion, velocity NED, body rates (ODOMETRY's wire order), then
        roll, pitch, yaw, latitude, longitude (rad) and altitude (m): one formula for
        `truth` and `state`, so both give the same numbers. Computed once per step (the
        bridge asks for `truth` and then `state` of the same step)."""
        cached = self._kinematics_cache
        if cached[0] == self._steps:  # nothing has moved since the last call
            return cached[1]
        # the readers called one by one: a loop over the nodes costs twice as much
        r0, r1, r2, r3, r4, r5, r6, r7, r8, r9, r10, r11 = self._truth_reads
        lat, lon, h, vn, ve, vd, roll, pitch, yaw, p, q, r = (
            r0(), r1(), r2(), r3(), r4(), r5(), r6(), r7(), r8(), r9(), r10(), r11())
        kin = kinematics_floats(lat, lon, h, vn, ve, vd, roll, pitch, yaw, p, q, r, self._lat0,
                                self._lon0, self._r_home_m, self._cos_lat0,
                                self.home.altitude_m)
        self._kinematics_cache = (self._steps, kin)
        return kin

    def truth(self) -> tuple[float, ...]:
        """The 13 floats of the controller's state message, in ODOMETRY's wire order:
        position NED (m), quaternion w-x-y-z (FRD -> NED), velocity NED (m/s), body rates
        FRD (rad/s). The same numbers as `state()`, without its arrays and its other
        readings: the bridge's critical path."""
        return self._kinematics()[:13]

    def state_values(self) -> tuple[float, ...]:
        """The state as 30 floats: PlantState's fields in order, each array spread out
        (t_s, position 3, velocity 3, euler 3, quaternion 4, body rates 3, specific force 3,
        rotor speeds 4, latitude_deg, longitude_deg, altitude_m, air velocity 3; layout in
        `sitl.state.STATE_VALUES`). The bridge logs and sends these every tick; `state()`
        builds the record from them."""
        (north, east, down, qw, qx, qy, qz, vn, ve, vd, p, q, r, roll, pitch, yaw, lat, lon,
         h) = self._kinematics()
        ax, ay, az, wn, we, wd, o1, o2, o3, o4 = [read() for read in self._extra_reads]
        return (self._steps * self.dt_s, north, east, down, vn, ve, vd, roll, pitch, yaw,
                qw, qx, qy, qz, p, q, r, ax * FT_M, ay * FT_M, az * FT_M, o1, o2, o3, o4,
                math.degrees(lat), math.degrees(lon), h,
                vn - wn * FT_M, ve - we * FT_M, vd - wd * FT_M)

    def state(self) -> PlantState:
        """`state_values` as a PlantState record (read-only arrays), for code that wants names."""
        return plant_state_from_values(self.state_values())

    def property(self, name: str) -> float:
        """Read any JSBSim property (slow path, for tests and diagnostics)."""
        return float(self._fdm[name])

    def close(self) -> None:
        """Nothing is left to release (the temporary files went at load); kept so that a
        plant is closed like the rest of a vehicle, and works as a context manager."""

    def __enter__(self) -> JsbsimQuad:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
