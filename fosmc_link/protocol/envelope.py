"""The envelope a controller believes: bounds beyond which a state is a corrupted datagram
or a vehicle out of control. Both the link and the in-process runner apply it."""

from __future__ import annotations

import math

#: bounds beyond which a state is not believed (a corrupted or hostile datagram)
MAX_POSITION_M = 1e6
MAX_VELOCITY_M_S = 1e3
MAX_RATE_RAD_S = 100.0


def plausible(pos, vel, quat, rates) -> bool:
    """Finite, within the bounds above, and a quaternion of norm 0.9..1.1 (`plausible_values`
    of the four vectors)."""
    x, y, z = pos
    vx, vy, vz = vel
    w, a, b, c = quat
    p, q, r = rates
    return plausible_values(x, y, z, vx, vy, vz, w, a, b, c, p, q, r)


def plausible_values(x: float, y: float, z: float, vx: float, vy: float, vz: float, w: float,
                     a: float, b: float, c: float, p: float, q: float, r: float) -> bool:
    """`plausible` of a state's 13 floats one by one (position, velocity, quaternion w-x-y-z,
    body rates). One chain of comparisons (NaN and inf fail them all): a quarter of the cost
    of map/max."""
    mp, mv, mr = MAX_POSITION_M, MAX_VELOCITY_M_S, MAX_RATE_RAD_S
    return (-mp <= x <= mp and -mp <= y <= mp and -mp <= z <= mp
            and -mv <= vx <= mv and -mv <= vy <= mv and -mv <= vz <= mv
            and -mr <= p <= mr and -mr <= q <= mr and -mr <= r <= mr
            and 0.9 <= w * w + a * a + b * b + c * c <= 1.1)


def implausibility(pos, vel, quat, rates) -> str:
    """Which of `plausible`'s bounds a state breaks, in words ("" if none): the message of a
    refusal (slow path)."""
    for name, values, bound, unit in (("position", pos, MAX_POSITION_M, "m"),
                                      ("velocity", vel, MAX_VELOCITY_M_S, "m/s"),
                                      ("body rate", rates, MAX_RATE_RAD_S, "rad/s")):
        for axis, v in zip("xyz" if name != "body rate" else "pqr", values, strict=True):
            if not math.isfinite(v):
                return f"{name} {axis} is {v}"
            if abs(v) > bound:
                return f"{name} {axis} = {v:.4g} {unit}, beyond +-{bound:g} {unit}"
    norm_sq = sum(c * c for c in quat)
    if not 0.9 <= norm_sq <= 1.1:
        return f"quaternion norm^2 = {norm_sq:.4g}, outside 0.9..1.1"
    return ""


def envelope_breach(t_usec: int, pos, vel, quat, rates) -> str:
    """What a lost vehicle's report says of a state `plausible` refuses (the link's
    VehicleLost, and the in-process runner, which stops where the link would); the empty
    string for a plausible state, at `plausible`'s cost."""
    if plausible(pos, vel, quat, rates):
        return ""
    return (f"the vehicle left the envelope the link believes at t = {t_usec * 1e-6:.3f} s: "
            f"{implausibility(pos, vel, quat, rates)}")


#: how long a link refuses every state as implausible before it calls the vehicle lost
ENVELOPE_TIMEOUT_S = 1.0
