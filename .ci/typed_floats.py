"""The compiled build's typed functions against their source, value for value.

Usage (from a folder outside the checkout, with the plain install's python):
    python CHECKOUT/.ci/typed_floats.py CHECKOUT [--cases 20000]

Each function that a .pxd types (C doubles for its arguments and locals) is called from the
installed, compiled module and from its .py in CHECKOUT, loaded as source, on the same
arguments: random floats of every scale, and the special ones (zeros of both signs, NaN, the
infinities, the largest and the smallest doubles). Every result must be the same bytes (each
float as its 8 bytes, so that -0.0 and 0.0 differ), but a NaN, which matches any NaN: a C
compiler may swap the operands of a commutative operation, and of two NaN operands the
machine keeps the first one's sign and payload, which Python cannot tell apart but by their
bytes. Every exception must be the same type with the same message. A module loaded as
source imports its neighbours from the install, so each function is compared on its own
body; a typed function it calls is compared on its own in turn. Exits 1, naming the function
and the arguments, on the first difference.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import math
import random
import struct
import sys
from pathlib import Path

SPECIAL = (0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, sys.float_info.max,
           -sys.float_info.max, 5e-324, -5e-324, 1e-300, math.pi, -math.tau)


def _float(rng: random.Random) -> float:
    pick = rng.random()
    if pick < 0.1:
        return rng.choice(SPECIAL)
    if pick < 0.6:
        return rng.uniform(-4.0, 4.0)  # angles, rates, unit quaternions, metres
    return rng.uniform(-1.0, 1.0) * 10.0 ** rng.randint(-12, 12)


def _floats(n: int):  # noqa: ANN202 - an argument maker
    return lambda rng: tuple(_float(rng) for _ in range(n))


def _wire(rng: random.Random) -> tuple:
    return (rng.randrange(0, 10**10), *_floats(13)(rng))


def _unit(rng: random.Random) -> tuple:
    return (*_floats(5)(rng), _floats(6)(rng))


def _mix(rng: random.Random) -> tuple:
    return (*_floats(4)(rng), tuple(_floats(4)(rng) for _ in range(4)))


def _steps(rng: random.Random) -> tuple:
    return (rng.randrange(0, 10**7), rng.randrange(0, 9), *_floats(5)(rng), _floats(6)(rng))


# module, function, argument maker: every function a .pxd declares cpdef
TYPED = (
    ("fosmc_link.control.frames", "_euler_rates", _floats(5)),
    ("fosmc_link.control.frames", "_euler_floats", _floats(4)),
    ("fosmc_link.control.frames", "_paper_values", _floats(13)),
    ("fosmc_link.control.frames", "state_values_from_wire", _wire),
    ("fosmc_link.control.trajectories.base", "_phasor_derivatives", _floats(5)),
    ("fosmc_link.control.trajectories.helix", "_helix_values", _floats(5)),
    ("fosmc_link.protocol.envelope", "plausible_values", _floats(13)),
    ("sitl.kinematics", "kinematics_floats", _floats(17)),
    ("sitl.fault_injector", "_virtual_floats", _floats(7)),
    ("sitl.fault_injector", "_inverse_mix", _mix),
    ("sitl.disturbances", "_sinusoid_values", _unit),
    ("sitl.disturbances", "_sinusoid_steps", _steps),
)


def _bytes(value: object) -> object:
    """A result as comparable bytes: floats by their 8 bytes, containers item by item."""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else struct.pack("<d", value)
    if isinstance(value, (tuple, list)):
        return (type(value).__name__, tuple(_bytes(v) for v in value))
    return (type(value).__name__, value)


def _outcome(function, args: tuple) -> object:  # noqa: ANN001 - either build's function
    try:
        return ("value", _bytes(function(*args)))
    except Exception as exc:  # noqa: BLE001 - the exception is the outcome compared
        return ("raised", type(exc).__name__, str(exc))


def _source(checkout: Path, module: str):  # noqa: ANN202 - a module object
    path = checkout / (module.replace(".", "/") + ".py")
    spec = importlib.util.spec_from_file_location(f"_source_{module.replace('.', '_')}", path)
    mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
    sys.modules[spec.name] = mod  # type: ignore[union-attr]  # (dataclasses look it up)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkout", type=Path)
    parser.add_argument("--cases", type=int, default=20_000)
    args = parser.parse_args()
    checkout = args.checkout.resolve()
    for module, name, make in TYPED:
        compiled = importlib.import_module(module)
        if not compiled.__file__.endswith((".so", ".pyd")):
            print(f"{module} is not compiled in this install ({compiled.__file__})")
            return 1
        typed, source = getattr(compiled, name), getattr(_source(checkout, module), name)
        rng = random.Random(f"{module}.{name}")
        raised = 0
        for _ in range(args.cases):
            call = make(rng)
            a, b = _outcome(typed, call), _outcome(source, call)
            if a != b:
                print(f"{module}.{name}{call!r}: compiled {a!r}, source {b!r}")
                return 1
            raised += a[0] == "raised"
        print(f"{module}.{name}: {args.cases} cases the same ({raised} raised)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
