"""Watch the vehicle with MAVSDK and take a motor's thrust away (pip install 'fosmc-link[gcs]').

Usage: python examples/mavsdk_watch.py [PORT]  (the bridge's gcs_target, default 14550)
"""

import sys
import time

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.failure.failure import Failure, FailureType, FailureUnit
from mavsdk.plugins.param.param import Param
from mavsdk.plugins.telemetry.telemetry import Telemetry

port = int(sys.argv[1]) if len(sys.argv) > 1 else 14550
mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
vehicle = mavsdk.first_autopilot(10.0)
if vehicle is None:
    sys.exit(f"no vehicle heard on UDP port {port} within 10 s")
telemetry = Telemetry(vehicle)
telemetry.subscribe_position(lambda p, _: print(f"altitude {p.relative_altitude_m:6.2f} m"))
Param(vehicle).set_param_int("SYS_FAILURE_EN", 1)  # the gate, as on PX4
time.sleep(2.0)
print("flight mode", telemetry.flight_mode().name, "| landed", telemetry.landed_state().name)
print("inject SLOW on motor 1:", Failure(vehicle).inject(FailureUnit.SYSTEM_MOTOR,
                                                           FailureType.SLOW, 1).name)
time.sleep(3.0)
