"""The largest value a flight's duration, rates and timeouts take, for the mission, the
bridge's configuration and the controller's command line alike.

A flight longer than a day is a campaign of flights (a day is about 1.5 h of wall time in
one process); JSBSim's step of 0.1 ms is ten times finer than the model needs; a speed
factor or a timeout past these is a typo, and a flight that never ends.
"""

UPPER_BOUNDS: dict[str, float] = {"duration_s": 86_400.0, "physics_hz": 10_000,
                                  "control_hz": 10_000, "speed_factor": 1_000.0,
                                  "command_timeout_s": 3_600.0, "peer_timeout_s": 3_600.0}
