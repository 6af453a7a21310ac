"""Who is who on the link, and how each process ends: the numbers both sides must agree on.

MAVLink identities follow MAVLink's component ids: the bridge answers as the autopilot
(what ground stations look for), the controller speaks as an onboard computer.
"""

from __future__ import annotations

BRIDGE_SYSTEM_ID = 1
BRIDGE_COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1: what ground stations look for
CONTROLLER_SYSTEM_ID = 1
CONTROLLER_COMPONENT_ID = 191  # MAV_COMP_ID_ONBOARD_COMPUTER
LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0

# -- exit codes, shared by the bridge, the controller and `fosmc-link` ------------------
EXIT_OK = 0
#: `fosmc-link run`: the mission's expectations do not hold
EXIT_FAILED = 1
#: a bad configuration or mission file
EXIT_CONFIG = 2
#: the peer went silent (bridge or controller), or a process of a run failed
EXIT_LINK_LOST = 3
#: the controller: too many non-finite states in a row
EXIT_NONFINITE = 4
#: the controller: the vehicle left the link's envelope, a flight's end with complete logs;
#: the bridge: the controller gave the flight up (MAV_CMD_DO_FLIGHTTERMINATION)
EXIT_VEHICLE_LOST = 5
#: stopped by a signal before the last tick
EXIT_INTERRUPTED = 130
