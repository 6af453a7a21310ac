"""The bridge's clock: the lockstep and the real-time loops.

Lockstep (the default): the bridge is the clock master. It sends the state at sim time
t, waits for the actuator message stamped t, then steps to the next tick; a state that
got no answer within 0.2 s of wall time is sent again, and a controller silent for
`peer_timeout_s` ends the flight (exit code 3). For an autopilot that boots on the sim
clock (PX4), `free_run_until_command` first steps at the wall clock's pace, motors off,
until its first actuator message, and `lockstep_newest` takes the newest command
stamped at or after t.

Real time: the bridge steps at the wall clock's pace (times `speed_factor`), holds the
last command, and cuts the motors (failsafe) when no command arrived for
`command_timeout_s` of wall time, or the one it holds is of a state older than that in
sim time; a command that comes back, of a state at most half that old, clears it. It
reads its sockets every tick, ahead of the wall clock or behind it (then what is
waiting, up to `DRAIN_MAX` datagrams), and flies the newest command only
(`CommandGate`). Falling behind by more than `BEHIND_EVENT_S` is an event, at most one
a second of wall time.

The loops drive a `Clocked` (sitl.bridge.Bridge): they own the time, it owns the
sockets, the vehicle and the logs.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mavlink2

from fosmc_link.protocol.ids import EXIT_INTERRUPTED, EXIT_LINK_LOST, EXIT_OK, EXIT_VEHICLE_LOST
from fosmc_link.protocol.mavlink_udp import MavlinkEndpoint
from sitl.bridge_log import BridgeCounters, say
from sitl.config import SimConfig
from sitl.gcs import GroundStation
from sitl.hil import ControlSample
from sitl.vehicle import SimulatedVehicle

RESEND_AFTER_S = 0.2  # wall time without an answer after which lockstep sends the state again
DRAIN_MAX = 512  # real time: datagrams read at most per tick once its deadline has passed
BEHIND_EVENT_S = 0.05  # real time: a tick this late against the wall clock is an event ...
BEHIND_EVENT_EVERY_S = 1.0  # ... at most one per this much wall time


@dataclass
class RealtimeStats:
    """What the real-time loop measured (the bridge summary's "realtime")."""

    max_command_age_s: float = 0.0  # the oldest state a command the motors ran on was of
    max_behind_s: float = 0.0  # how late a tick started at most, against the wall clock
    late_ticks: int = 0  # ticks that started more than a tick late

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class CommandGate:
    """Real time: which of the controller's commands the bridge takes. The newest wins: a
    command of a state older than the one held is superseded; a command of a state older
    than `command_timeout_usec` against the sim clock is expired; both are dropped and
    counted (`superseded_controls`, `expired_controls`). It keeps the loop's `stats`."""

    def __init__(self, config: SimConfig, counters: BridgeCounters) -> None:
        self.command_timeout_usec = round(config.command_timeout_s * 1e6)
        self.counters = counters
        self.stats = RealtimeStats()

    def admit(self, sample: ControlSample, held: ControlSample | None, sim_usec: int) -> bool:
        if held is not None and sample.time_usec < held.time_usec:
            self.counters.superseded_controls += 1
            return False
        if sim_usec - sample.time_usec > self.command_timeout_usec:
            self.counters.expired_controls += 1
            return False
        return True


class Clocked(Protocol):
    """What the loops drive: the bridge's state and its per-tick work."""

    config: SimConfig
    counters: BridgeCounters
    vehicle: SimulatedVehicle
    sim: MavlinkEndpoint  # the controller's socket
    station: GroundStation
    controller_addr: tuple[str, int] | None
    latest: ControlSample | None  # the controller's last accepted command
    failsafe: bool
    stopping: bool  # a signal, or the controller's termination: end at the next look
    terminated: bool  # the controller sent MAV_CMD_DO_FLIGHTTERMINATION
    gate: CommandGate | None  # real time's: which commands it takes, and its stats
    lockstep_from_s: float | None  # free-running: the sim time lockstep began

    def poll(self, timeout_s: float) -> int: ...

    def command_now(self) -> tuple[tuple[float, ...], bool]: ...

    def send_state(self, v: tuple[float, ...]) -> None: ...

    def tick(self, state: tuple[float, ...], send_next: bool = False) -> tuple[float, ...]: ...

    def event(self, text: str) -> None: ...

    def finish(self, state: tuple[float, ...], *, interrupted: bool = False) -> None: ...


def wait_for_controller(b: Clocked) -> bool:
    """Wait up to `peer_timeout_s` for the controller's first message; True once it came."""
    sys_id, comp_id = b.config.autopilot_id
    say(f"waiting for a controller on {b.config.sim_transport} {b.sim.address[0]}:"
        f"{b.sim.address[1]} (HEARTBEAT from system {sys_id}, component {comp_id})")
    start = time.monotonic()
    next_hb = 0.0
    while b.controller_addr is None and not b.stopping:
        now = time.monotonic()
        if now - start > b.config.peer_timeout_s:
            return False
        if now >= next_hb:  # let ground stations see the vehicle while we wait
            next_hb = now + 1.0
            b.station.heartbeat_now()
            b.station.send_telemetry(b.vehicle.plant.state_values(), (0.0,) * 4,
                                     b.command_now()[1])
        b.poll(0.1)
    return b.controller_addr is not None


def _answers(command: ControlSample | None, t_usec: int, newest: bool) -> bool:
    """Whether `command` answers the state at `t_usec`: stamped exactly t_usec, or with
    `newest` (lockstep_newest) at or after it."""
    return command is not None and (command.time_usec == t_usec
                                    or (newest and command.time_usec > t_usec))


def _await_command(b: Clocked, t_usec: int, state: tuple[float, ...]) -> bool:
    """Lockstep: poll until the command stamped `t_usec` came (True), the bridge stops
    (True, with `stopping`), or the controller was silent too long (False)."""
    waited = 0.0
    last_send = time.monotonic()
    newest = b.config.lockstep_newest
    while not b.stopping and not _answers(b.latest, t_usec, newest):
        before = b.latest
        b.poll(0.05)
        if b.latest is not before and b.latest is not None \
                and not _answers(b.latest, t_usec, newest):
            b.counters.stale_controls += 1  # a command of another state
        now = time.monotonic()
        if now - last_send > RESEND_AFTER_S:  # a datagram may be lost: send the state again
            waited += now - last_send
            last_send = now
            b.counters.resent_states += 1
            b.send_state(state)
            if waited > b.config.peer_timeout_s:
                b.event(f"controller silent for {waited:.1f} s: stopping")
                return False
    return True


def run_lockstep(b: Clocked) -> int:
    """Fly in lockstep until `n_ticks` (or forever); the process's exit code."""
    cfg = b.config
    if not wait_for_controller(b):
        if b.stopping:  # a signal, or a termination, before the first tick
            return _end(b, b.vehicle.plant.state_values(), 0)
        say(f"no controller after {cfg.peer_timeout_s:g} s: giving up")
        return EXIT_LINK_LOST
    state = b.vehicle.plant.state_values()
    k = 0
    n_ticks = cfg.n_ticks
    tick_usec = 1_000_000 // cfg.control_hz
    if cfg.free_run_until_command:
        ran = _free_run(b, state)
        if ran is None:
            return EXIT_LINK_LOST
        state, k = ran
    else:
        b.send_state(state)
    while (n_ticks is None or k < n_ticks) and not b.stopping:
        if not _await_command(b, k * tick_usec, state):
            return EXIT_LINK_LOST
        if b.stopping:
            break
        last_tick = n_ticks is not None and k + 1 >= n_ticks
        state = b.tick(state, send_next=not last_tick)
        k += 1
    return _end(b, state, k)


def _free_run(b: Clocked, state: tuple[float, ...]) -> tuple[tuple[float, ...], int] | None:
    """Lockstep's start for an autopilot that boots on the sim clock: send each state and
    step at the wall clock's pace (times `speed_factor`), motors off, until the first
    actuator message (or the end, or a signal). The state and tick lockstep goes on from,
    that state already sent; None when no command came within `peer_timeout_s` of wall
    time. Which tick that is depends on the wall clock; a flight repeats bit for bit when
    the autopilot's commands until then are disarmed."""
    cfg = b.config
    tick_s = 1.0 / cfg.control_hz / cfg.speed_factor
    n_ticks = cfg.n_ticks
    start = time.monotonic()
    k = 0
    while True:
        b.send_state(state)
        deadline = start + (k + 1) * tick_s
        while b.latest is None and not b.stopping and time.monotonic() < deadline:
            b.poll(max(0.0, deadline - time.monotonic()))
        if b.latest is not None or b.stopping or (n_ticks is not None and k + 1 >= n_ticks):
            break
        if time.monotonic() - start > cfg.peer_timeout_s:
            say(f"no actuator message after {cfg.peer_timeout_s:g} s of free running: "
                "giving up")
            return None
        state = b.tick(state)
        k += 1
    b.lockstep_from_s = k / cfg.control_hz
    say(f"first actuator message: lockstep from t={b.lockstep_from_s:.3f}s (tick {k})")
    return state, k


def _wait_until(b: Clocked, deadline: float, last_cmd_wall: float) -> float:
    """Real time: read both sockets until the wall clock reaches `deadline`, and past it
    what is already waiting (up to DRAIN_MAX datagrams): a loop behind the wall clock reads
    every tick too. Returns the wall time of the last command taken (a new one clears a
    failsafe)."""
    drained = 0
    while not b.stopping:
        remaining = deadline - time.monotonic()
        before = b.latest
        if remaining > 0:
            b.poll(remaining)
        elif drained >= DRAIN_MAX or not b.poll(0.0):
            break
        else:
            drained += 1
        latest = b.latest
        if latest is not before:
            last_cmd_wall = time.monotonic()
            # a fresh command clears a failsafe; half the timeout is the hysteresis that keeps
            # a backlog's last old commands from clearing it only for the next tick to cut
            if b.failsafe and latest is not None and \
                    _age_s(b, latest) <= 0.5 * b.config.command_timeout_s:
                b.failsafe = False
                b.event("commands again: failsafe cleared")
    return last_cmd_wall


def _age_s(b: Clocked, command: ControlSample) -> float:
    """How old, in sim time, the state is that `command` answers."""
    return b.vehicle.t_s - command.time_usec * 1e-6


def _failsafe_if_stale(b: Clocked, silent_s: float) -> None:
    """Cut the motors when no command came for `command_timeout_s` of wall time (`silent_s`)
    or the one held is of a state older than that in sim time."""
    latest, timeout_s = b.latest, b.config.command_timeout_s
    if b.failsafe or latest is None:
        return
    age_s = _age_s(b, latest)
    if silent_s <= timeout_s and age_s <= timeout_s:
        return
    b.failsafe = True
    b.counters.failsafes += 1
    b.event(f"failsafe: no actuator command for {silent_s:.2f} s, the last of a state "
            f"{age_s:.3f} s old (timeout {timeout_s:g} s): motors off")
    b.station.statustext("failsafe: controller lost, motors off",
                         mavlink2.MAV_SEVERITY_CRITICAL)


def _note_lateness(b: Clocked, late_s: float, tick_s: float, next_event: float) -> float:
    """Count a tick that started `late_s` after its time (late: more than a tick); say so
    beyond BEHIND_EVENT_S, once per BEHIND_EVENT_EVERY_S of wall time. The wall time after
    which the next such event may come."""
    stats = b.gate.stats  # type: ignore[union-attr]
    stats.max_behind_s = max(stats.max_behind_s, late_s)
    if late_s <= tick_s:
        return next_event
    stats.late_ticks += 1
    now = time.monotonic()
    if late_s <= BEHIND_EVENT_S or now < next_event:
        return next_event
    b.event(f"behind the wall clock by {late_s:.3f} s ({stats.late_ticks} late ticks so far)")
    return now + BEHIND_EVENT_EVERY_S


def run_realtime(b: Clocked) -> int:
    """Fly at the wall clock's pace until `n_ticks` (or forever); the exit code."""
    cfg = b.config
    wait_for_controller(b)  # in real time we fly on (motors off) without one
    state = b.vehicle.plant.state_values()
    tick_s = 1.0 / cfg.control_hz / cfg.speed_factor
    n_ticks = cfg.n_ticks
    start = time.monotonic()
    last_cmd_wall = start
    next_event = start
    assert b.gate is not None, "a real-time bridge has a CommandGate"
    stats = b.gate.stats
    k = 0
    while (n_ticks is None or k < n_ticks) and not b.stopping:
        b.send_state(state)
        deadline = start + (k + 1) * tick_s
        last_cmd_wall = _wait_until(b, deadline, last_cmd_wall)
        now = time.monotonic()
        next_event = _note_lateness(b, now - deadline, tick_s, next_event)
        _failsafe_if_stale(b, now - last_cmd_wall)
        latest = b.latest
        if latest is not None and latest.armed and not b.failsafe:
            stats.max_command_age_s = max(stats.max_command_age_s, _age_s(b, latest))
        state = b.tick(state)
        k += 1
    return _end(b, state, k)


def _end(b: Clocked, state: tuple[float, ...], k: int) -> int:
    """The flight's end after `k` ticks, told to the controller and the ground stations;
    the exit code: a signal before the last tick (or in a flight without one) is an
    interruption, never a complete flight."""
    n_ticks = b.config.n_ticks
    interrupted = b.stopping and not b.terminated and (n_ticks is None or k < n_ticks)
    b.finish(state, interrupted=interrupted)
    if b.terminated:
        return EXIT_VEHICLE_LOST
    return EXIT_INTERRUPTED if interrupted else EXIT_OK
