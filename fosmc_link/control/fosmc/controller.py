"""The FOSMC flight controller: position loop + adaptive FOSMC law (Eq. 37-40) + mixer,
on the `Controller` interface of control.base (any preset: paper, tuned, their
beta = 0 variants, classic eta*sign(s) SMC).

`command_values` on floats is the implementation; `last_output_values` gives the rest of
its step as floats. `update` (the Controller protocol) builds the records from them
(shell.py, the part it shares with the fault-tolerant controller).
"""

from __future__ import annotations

from fosmc_link.control.fosmc.law import FosmcGains
from fosmc_link.control.fosmc.shell import FosmcShell, check
from fosmc_link.control.mixer import Mixer
from fosmc_link.control.model import QuadModel, rotor_speed_sum
from fosmc_link.control.position_loop import PositionGains


class FosmcController(FosmcShell):
    """Position loop + adaptive FOSMC (Eq. 37-40) + mixer."""

    def __init__(self, model: QuadModel, gains: FosmcGains, dt_s: float,
                 position_gains: PositionGains = PositionGains(), name: str = "fosmc") -> None:
        self.mixer = Mixer(model)
        super().__init__(model, gains, gains, dt_s, position_gains, name)

    def reset(self) -> None:
        super().reset()
        self._rotor_speed_sum = 0.0  # Omega of the last command (gyroscopic terms)

    def command_values(self, state: tuple[float, ...], ref: tuple[float, ...]) -> list[float]:
        """FosmcShell.command_values: the law's U through the mixer."""
        t_s = check(state, ref)
        att, u, s = self.track(state, ref, ref[15:18], self._rotor_speed_sum)
        cmd, _, achieved, saturated, _ = self.mixer.allocate(*u)
        self._rotor_speed_sum = rotor_speed_sum(self.mixer.omega_from_cmd(cmd))
        return self.keep(t_s, cmd, u, achieved, saturated, s, att)
