"""The adaptive fractional-order sliding-mode law of Shi et al. (2020), Eq. 11-40.

Four channels, z, phi, theta, psi, in the paper's frame (z up). For each channel

    e1 = y - y_r,   s = de1/dt + (c + k) e1                                   (Eq. 11)
    U  = equivalent control - lambda |s|^alpha D^beta sign(s) - d_hat - f_hat (Eq. 37-40)

with the adaptive estimates integrated from their rates (Eq. 33-36 print the estimates;
the Lyapunov proof needs the rates):

    f1_hat' = l11 s_z cos(phi) cos(theta)     dz_hat'   = l12 s_z
    f2_hat' = (l21 / Ix) s_phi                dphi_hat' = l22 s_phi     (and theta, psi alike)

Errata applied: e2 for phi, theta, psi uses c2, c3, c4 (the text repeats c1);
U4's coupling term is phidot*thetadot (Eq. 24 prints phidot*psidot); rotational
drag is K*rate*|rate|. Terms the paper lacks are named options that are zero in
the "paper" preset:

- `linear_gain`: a linear reaching term -k_s*s (without it, U_eq alone keeps s at
  s(0) and the error at s(0)/(c+k));
- `boundary_layer`: sat(s/phi) in place of sign(s) inside D^beta. At a 250 Hz
  control rate, sign(s) flips every tick once s is small, and D^beta of that
  flip-flop is amplified by about (2/h)^beta (12x at 4 ms): a period-2 chatter;
- `switching_limit`: a bound on |lambda |s|^alpha D^beta sign(s)| (the first
  sample's D^beta impulse is h^-beta);
- `estimate_limit`: bounds on f_hat and d_hat (projection; the proof has none).

Pure: numbers in, numbers out. The caller supplies the time step. `FosmcLaw.step` on
Python floats is the law's one implementation; records (ControlOutput) are built from its
floats by the caller, at the edge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from fosmc_link.control.fosmc.fractional import fractional_derivative
from fosmc_link.control.model import QuadModel

CHANNELS = ("z", "phi", "theta", "psi")


@dataclass(frozen=True, slots=True)
class ChannelGains:
    """Gains of one channel. Units follow the channel (m or rad)."""

    c: float  # e2 = de1 + c e1
    k: float  # s = e2 + k e1
    lam: float  # lambda of the switching law, Eq. 20
    alpha: float  # power on |s|, in [0, 1)
    beta: float  # fractional order of D^beta sign(s), in [0, 1); 0 = integer order
    l_fault: float  # l_i1 of the fault estimate's rate
    l_dist: float  # l_i2 of the disturbance estimate's rate
    linear_gain: float = 0.0  # option (not in the paper): -linear_gain * s
    boundary_layer: float = 0.0  # option: sign(s) -> sat(s / boundary_layer); 0 = sign
    switching_limit: float = math.inf  # option: bound on the switching term
    estimate_limit: tuple[float, float] = (math.inf, math.inf)  # option: |f_hat|, |d_hat| bounds

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            values = value if isinstance(value, tuple) else (value,)
            for v in values:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
                    raise ValueError(f"gain {f.name} must be a number, got {value!r}")
                if v < 0:
                    raise ValueError(f"gain {f.name} must be >= 0, got {value!r}")
        if not self.alpha < 1.0:
            raise ValueError(f"gain alpha must be in [0, 1), got {self.alpha}")
        if not self.beta < 1.0:
            raise ValueError(f"gain beta must be in [0, 1), got {self.beta}")
        if self.c + self.k <= 0:
            raise ValueError("gains c + k must be > 0")


@dataclass(frozen=True, slots=True)
class FosmcGains:
    z: ChannelGains
    phi: ChannelGains
    theta: ChannelGains
    psi: ChannelGains
    #: "soe" (O(1) per step) or "full" (reference, O(n) per step) fractional operator
    fractional_method: str = "soe"

    def channel(self, name: str) -> ChannelGains:
        return getattr(self, name)

    def with_overrides(self, overrides: dict[str, Any]) -> FosmcGains:
        """Per-gain changes: {"lam": 3.0} for every channel or {"phi.lam": 3.0} for one."""
        new = {name: self.channel(name) for name in CHANNELS}
        method = self.fractional_method
        gain_names = {f.name for f in fields(ChannelGains)}
        for key, value in overrides.items():
            if key == "fractional_method":
                method = value
                continue
            chan, _, gain = key.rpartition(".")
            targets = [chan] if chan else list(CHANNELS)
            if chan and chan not in CHANNELS:
                raise ValueError(f"unknown channel {chan!r} in gain {key!r}; expected {CHANNELS}")
            if gain not in gain_names:
                raise ValueError(f"unknown gain {gain!r}; expected one of {sorted(gain_names)}")
            if gain == "estimate_limit":
                value = tuple(value)
            for t in targets:
                new[t] = replace(new[t], **{gain: value})
        return FosmcGains(**new, fractional_method=method)


def _paper_channel(c: float, k: float, l_fault: float, l_dist: float) -> ChannelGains:
    return ChannelGains(c=c, k=k, lam=0.002, alpha=0.5, beta=0.4, l_fault=l_fault, l_dist=l_dist)


#: Shi et al. §IV exactly: c = (25, 2.5, 12, 14), k = (2, 80, 80, 0.5), lambda = 0.002,
#: alpha = 0.5, beta = 0.4. The paper gives no l_ij. We set them to 0: with the printed
#: lambda the switching term is negligible, so any l > 0 makes s' = -d_hat, d_hat' = l s,
#: an undamped oscillator that the sample delay destabilises (docs/controller.md
#: gives the measurement). Fly `paper` with {"l_fault": ..., "l_dist": ...} to see it.
PAPER = FosmcGains(
    z=_paper_channel(25.0, 2.0, 0.0, 0.0),
    phi=_paper_channel(2.5, 80.0, 0.0, 0.0),
    theta=_paper_channel(12.0, 80.0, 0.0, 0.0),
    psi=_paper_channel(14.0, 0.5, 0.0, 0.0),
)

# roll and pitch share their gains (a symmetric vehicle)
_TUNED_TILT = ChannelGains(c=10.0, k=10.0, lam=5.0, alpha=0.5, beta=0.4, l_fault=0.0,
                           l_dist=20.0, linear_gain=20.0, boundary_layer=0.05,
                           switching_limit=20.0, estimate_limit=(0.05, 20.0))

#: Tuned on the JSBSim plant (docs/controller.md gives the gains and the figures).
TUNED = FosmcGains(
    z=ChannelGains(c=2.0, k=2.0, lam=5.0, alpha=0.5, beta=0.4, l_fault=40.0, l_dist=1.0,
                   linear_gain=4.0, boundary_layer=0.05, switching_limit=10.0,
                   estimate_limit=(5.0, 10.0)),
    phi=_TUNED_TILT,
    theta=_TUNED_TILT,
    psi=ChannelGains(c=4.0, k=4.0, lam=2.0, alpha=0.5, beta=0.4, l_fault=0.0, l_dist=5.0,
                     linear_gain=8.0, boundary_layer=0.05, switching_limit=5.0,
                     estimate_limit=(0.01, 10.0)),
)


def _beta0(g: FosmcGains) -> FosmcGains:
    return g.with_overrides({"beta": 0.0})


#: TUNED with a slower attitude loop (c = k = 4, linear gain 6 on roll and pitch) for links
#: with tens of milliseconds of latency: TUNED loses the hover at 20 ms each way.
TUNED_SOFT = TUNED.with_overrides({"phi.c": 4.0, "phi.k": 4.0, "theta.c": 4.0, "theta.k": 4.0,
                                   "phi.linear_gain": 6.0, "theta.linear_gain": 6.0})

PRESETS: dict[str, FosmcGains] = {
    "paper": PAPER,
    "tuned": TUNED,
    "tuned-soft": TUNED_SOFT,
    "paper-beta0": _beta0(PAPER),  # the paper's comparison: the same law, integer order
    "tuned-beta0": _beta0(TUNED),
}


def preset(name: str) -> FosmcGains:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(
            f"unknown FOSMC preset {name!r}; expected one of {sorted(PRESETS)}") from None


def wrap_angle(a: float) -> float:
    return math.remainder(a, math.tau)


def _unit_clamp(x: float) -> float:
    return -1.0 if x < -1.0 else 1.0 if x > 1.0 else x


def _sign(x: float) -> float:
    return 1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0


@dataclass
class FosmcLaw:
    """Streaming adaptive FOSMC. Call `step` once per control period `dt_s`.

    `step` is the law's one implementation: Python floats, channel by channel, since on
    4-element vectors numpy spends more time dispatching than computing (a step took 60 us
    with arrays). Its pieces are the surfaces (Eq. 11), the switching term (Eq. 20 with the
    options), the equivalent control (Eq. 37-40) and the adaptive estimates (Eq. 33-36 as
    rates); each is written out for the four channels (z, phi, theta, psi), a third of the
    cost of loops or comprehensions in CPython."""

    model: QuadModel
    gains: FosmcGains
    dt_s: float
    _groups: list = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt_s) and self.dt_s > 0):
            raise ValueError(f"dt_s must be > 0, got {self.dt_s!r}")
        g = [self.gains.channel(n) for n in CHANNELS]
        self._set_gain_terms(g)
        self._set_model_terms(self.model)
        # one fractional operator per distinct beta, each over its channels
        by_beta: dict[float, list[int]] = {}
        for i, ch in enumerate(g):
            by_beta.setdefault(ch.beta, []).append(i)
        self._groups = [
            (idx, fractional_derivative(beta, self.dt_s, len(idx),
                                        self.gains.fractional_method))
            for beta, idx in by_beta.items()
        ]
        # the usual case, one beta for all four channels: one call, no reindexing
        self._single_op = self._groups[0][1] if len(self._groups) == 1 else None
        self.reset()

    def _set_gain_terms(self, g: list[ChannelGains]) -> None:
        """The gains `step` reads, per channel as tuples of floats, looked up once."""
        self._c_plus_k = tuple(ch.c + ch.k for ch in g)
        self._lam = tuple(float(ch.lam) for ch in g)
        self._alpha = tuple(float(ch.alpha) for ch in g)
        self._lin = tuple(float(ch.linear_gain) for ch in g)
        # 0 marks a channel with sign(s), otherwise 1 / boundary layer
        self._inv_layer = tuple(1.0 / ch.boundary_layer if ch.boundary_layer > 0 else 0.0
                                for ch in g)
        self._sw_lim = tuple(float(ch.switching_limit) for ch in g)
        self._l_fault = tuple(float(ch.l_fault) for ch in g)
        self._l_dist = tuple(float(ch.l_dist) for ch in g)
        self._f_lim = tuple(float(ch.estimate_limit[0]) for ch in g)
        self._d_lim = tuple(float(ch.estimate_limit[1]) for ch in g)

    def _set_model_terms(self, model: QuadModel) -> None:
        """The model terms of Eq. 33-40 `step` reads, with the coupling and gyroscopic
        factors ready (SI units, paper frame)."""
        ix, iy, iz = model.inertia_kg_m2
        self._fault_rate_scale = (1.0 / ix, 1.0 / iy, 1.0 / iz)
        ir = model.gyroscopic_sign * model.rotor_inertia_kg_m2
        # Eq. 37-40's model terms, with the coupling (c) and gyroscopic (g) factors ready
        self._terms = (model.mass_kg, model.gravity_m_s2, ix, iy, iz, model.drag_coeff_n_s_m[2],
                       *model.rot_drag_coeff_n_m_s2,
                       -(iy - iz) / ix, ir / ix, -(iz - ix) / iy, ir / iy, -(ix - iy) / iz)

    def reset(self) -> None:
        self._fault_hat = [0.0] * 4
        self._dist_hat = [0.0] * 4
        for _, op in self._groups:
            op.reset()

    @property
    def fault_hat_values(self) -> list[float]:
        """f_hat as floats (the list the law holds: do not modify)."""
        return self._fault_hat

    @property
    def dist_hat_values(self) -> list[float]:
        """d_hat as floats (the list the law holds: do not modify)."""
        return self._dist_hat

    @property
    def fault_hat(self) -> np.ndarray:
        """f_hat_1 (N), f_hat_2..4 (N*m): a copy."""
        return np.array(self._fault_hat)

    @property
    def dist_hat(self) -> np.ndarray:
        """d_hat_z (m/s^2), d_hat_phi.. (rad/s^2): a copy."""
        return np.array(self._dist_hat)

    def hold_estimates(self, fault_before: list[float], dist_before: list[float],
                       channels: tuple[int, ...]) -> None:
        """Put back the f_hat and d_hat of `channels` (0 = z .. 3 = psi) from the lists read
        (`fault_hat_values`, `dist_hat_values`) before the last `step`: for a controller
        whose allocator did not give that channel what the law asked (anti-windup)."""
        fault, dist = list(self._fault_hat), list(self._dist_hat)
        for i in channels:
            fault[i], dist[i] = fault_before[i], dist_before[i]
        self._fault_hat, self._dist_hat = fault, dist

    def step(self, y: list[float], y_rate: list[float], ref: tuple[float, ...],
             ref_rate: tuple[float, ...], ref_accel: tuple[float, ...],
             rotor_speed_sum_rad_s: float) -> tuple[list[float], ...]:
        """One step. y = (z, phi, theta, psi) and y_rate their rates (m, rad, m/s, rad/s, paper
        frame); the reference's value, rate and acceleration are 4 floats each in the same
        channel order; `rotor_speed_sum_rad_s` is Omega of the gyroscopic terms (rad/s, from
        the last command). Returns lists (u, s, e1, switching): U_1 (N), U_2..U_4 (N*m);
        the estimates after the step are `fault_hat_values`, `dist_hat_values`."""
        # the surfaces (Eq. 11) inline: a call of their own costs 2 % of the step
        z, phi, theta, psi = y
        dz, dphi, dtheta, dpsi = y_rate
        e0, e1, e2 = z - ref[0], phi - ref[1], theta - ref[2]
        e3 = wrap_angle(psi - ref[3])
        d = (dz - ref_rate[0], dphi - ref_rate[1], dtheta - ref_rate[2], dpsi - ref_rate[3])
        d0, d1, d2, d3 = d
        c0, c1, c2, c3 = self._c_plus_k
        s = [d0 + c0 * e0, d1 + c1 * e1, d2 + c2 * e2, d3 + c3 * e3]
        switching = self._switching(s)
        cc = math.cos(phi) * math.cos(theta)
        u = self._equivalent_control(y_rate, d, ref_accel, switching, rotor_speed_sum_rad_s, cc)
        self._adapt(s, cc)
        return u, s, [e0, e1, e2, e3], switching

    def _switching(self, s: list[float]) -> list[float]:
        """lambda |s|^alpha D^beta sign(s), limited, plus the linear reaching term (Eq. 20 and
        the options), in the channel's acceleration units."""
        s0, s1, s2, s3 = s
        # sign(s), or s / boundary layer clamped to [-1, 1] (clamps as conditional
        # expressions: min(max()) costs 7x as much)
        il0, il1, il2, il3 = self._inv_layer
        sign_s = [_unit_clamp(s0 * il0) if il0 else _sign(s0),
                  _unit_clamp(s1 * il1) if il1 else _sign(s1),
                  _unit_clamp(s2 * il2) if il2 else _sign(s2),
                  _unit_clamp(s3 * il3) if il3 else _sign(s3)]
        op = self._single_op
        ds0, ds1, ds2, ds3 = (op.step_floats(sign_s) if op is not None
                              else self._fractional_by_group(sign_s))
        lam0, lam1, lam2, lam3 = self._lam
        a0, a1, a2, a3 = self._alpha
        l0, l1, l2, l3 = self._sw_lim
        k0, k1, k2, k3 = self._lin
        x0, x1 = lam0 * abs(s0) ** a0 * ds0, lam1 * abs(s1) ** a1 * ds1
        x2, x3 = lam2 * abs(s2) ** a2 * ds2, lam3 * abs(s3) ** a3 * ds3
        return [(-l0 if x0 < -l0 else l0 if x0 > l0 else x0) + k0 * s0,
                (-l1 if x1 < -l1 else l1 if x1 > l1 else x1) + k1 * s1,
                (-l2 if x2 < -l2 else l2 if x2 > l2 else x2) + k2 * s2,
                (-l3 if x3 < -l3 else l3 if x3 > l3 else x3) + k3 * s3]

    def _fractional_by_group(self, sign_s: list[float]) -> list[float]:
        """D^beta sign(s) when the channels' betas differ: one operator per beta."""
        dsign = [0.0] * 4
        for idx, op in self._groups:
            for i, v in zip(idx, op.step_floats([sign_s[i] for i in idx]), strict=True):
                dsign[i] = v
        return dsign

    def _equivalent_control(self, y_rate: list[float], d: tuple[float, ...],
                            ref_accel: tuple[float, ...], switching: list[float], om: float,
                            cc: float) -> list[float]:
        """Eq. 37-40: U from the model terms, the bracketed acceleration each channel should
        have and the estimates before this step's update; `cc` = cos(phi) cos(theta)."""
        m, g0, ix, iy, iz, kdz, kax, kay, kaz, cx, gx, cy, gy, cz = self._terms
        dz, dphi, dtheta, dpsi = y_rate
        d0, d1, d2, d3 = d
        c0, c1, c2, c3 = self._c_plus_k
        dh0, dh1, dh2, dh3 = self._dist_hat
        fh0, fh1, fh2, fh3 = self._fault_hat
        common0 = ref_accel[0] - c0 * d0 - switching[0] - dh0
        common1 = ref_accel[1] - c1 * d1 - switching[1] - dh1
        common2 = ref_accel[2] - c2 * d2 - switching[2] - dh2
        common3 = ref_accel[3] - c3 * d3 - switching[3] - dh3
        cc_safe = math.copysign(max(abs(cc), 0.1), cc) if cc != 0.0 else 0.1
        return [
            m / cc_safe * (g0 + kdz * dz / m + common0) - fh0,
            ix * (cx * dtheta * dpsi + kax * dphi * abs(dphi) / ix
                  + gx * om * dtheta + common1) - fh1,
            iy * (cy * dphi * dpsi + kay * dtheta * abs(dtheta) / iy
                  - gy * om * dphi + common2) - fh2,
            iz * (cz * dphi * dtheta + kaz * dpsi * abs(dpsi) / iz
                  + common3) - fh3,
        ]

    def _adapt(self, s: list[float], cc: float) -> None:
        """The adaptive laws as rates (Eq. 33-36, see the module docstring), explicit Euler
        over the control period, then the projection onto `estimate_limit`."""
        s0, s1, s2, s3 = s
        h = self.dt_s
        # f_hat (the thrust and moment faults)
        sx, sy, sz = self._fault_rate_scale
        lf0, lf1, lf2, lf3 = self._l_fault
        fl0, fl1, fl2, fl3 = self._f_lim
        fh0, fh1, fh2, fh3 = self._fault_hat
        f0, f1 = fh0 + h * (lf0 * s0 * cc), fh1 + h * (lf1 * s1 * sx)
        f2, f3 = fh2 + h * (lf2 * s2 * sy), fh3 + h * (lf3 * s3 * sz)
        self._fault_hat = [-fl0 if f0 < -fl0 else fl0 if f0 > fl0 else f0,
                           -fl1 if f1 < -fl1 else fl1 if f1 > fl1 else f1,
                           -fl2 if f2 < -fl2 else fl2 if f2 > fl2 else f2,
                           -fl3 if f3 < -fl3 else fl3 if f3 > fl3 else f3]
        # d_hat (the lumped disturbance accelerations)
        ld0, ld1, ld2, ld3 = self._l_dist
        dl0, dl1, dl2, dl3 = self._d_lim
        dh0, dh1, dh2, dh3 = self._dist_hat
        g0, g1 = dh0 + h * ld0 * s0, dh1 + h * ld1 * s1
        g2, g3 = dh2 + h * ld2 * s2, dh3 + h * ld3 * s3
        self._dist_hat = [-dl0 if g0 < -dl0 else dl0 if g0 > dl0 else g0,
                          -dl1 if g1 < -dl1 else dl1 if g1 > dl1 else g1,
                          -dl2 if g2 < -dl2 else dl2 if g2 > dl2 else g2,
                          -dl3 if g3 < -dl3 else dl3 if g3 > dl3 else g3]
