"""Command line: `fosmc-link <command>`."""

from __future__ import annotations

import argparse
import sys


def _hover_check(args: argparse.Namespace) -> int:
    import numpy as np

    from sitl.plant import InitialState, JsbsimQuad

    with JsbsimQuad(dt_s=args.dt, initial=InitialState(position_ned_m=(0, 0, -2))) as plant:
        u = plant.params.hover_command
        steps = round(args.duration / args.dt)
        for _ in range(steps):
            plant.step([u] * 4)
        s = plant.state()
    drift_mm = (-s.position_ned_m[2] - 2.0) * 1e3
    print(f"hover check: {args.duration:.1f} s at dt {args.dt * 1e3:.2f} ms, u = {u:.4f}")
    horizontal_m = np.hypot(*s.position_ned_m[:2])
    print(f"  altitude drift {drift_mm:+.4f} mm, horizontal {horizontal_m:.2e} m")
    return 0 if abs(drift_mm) <= 1.0 else 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fosmc-link", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    hc = sub.add_parser("hover-check", help="open-loop hover of the JSBSim plant")
    hc.add_argument("--duration", type=float, default=10.0, help="seconds (default 10)")
    hc.add_argument("--dt", type=float, default=0.001, help="physics step, s (default 0.001)")
    hc.set_defaults(func=_hover_check)
    args = parser.parse_args(argv)
    return int(args.func(args))


if __name__ == "__main__":
    sys.exit(main())
