"""`fosmc-link campaign` and `fosmc-link envelope`: a campaign on Dask, and its envelope.

    fosmc-link campaign campaigns/fault-envelope.toml --workers 2 --out runs/envelope --plot
    fosmc-link envelope runs/envelope/results.parquet
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from fosmc_link.protocol.ids import EXIT_CONFIG as EXIT_MISSION
from fosmc_link.protocol.ids import EXIT_INTERRUPTED, EXIT_OK
from fosmc_link.protocol.ids import EXIT_LINK_LOST as EXIT_FLIGHT  # a flight raised


def _campaign(args: argparse.Namespace) -> int:
    from fosmc_link.experiment.campaign import run_campaign
    from fosmc_link.experiment.campaign_spec import CampaignError, load_campaign

    try:
        campaign = load_campaign(args.campaign, args.transport)
        out = args.out or Path("runs") / f"{campaign.name}-campaign"
        print(f"campaign {campaign.name}: {len(campaign)} flights over "
              f"{', '.join(campaign.axes)} ({campaign.transport}); table: {out}",
              file=sys.stderr)
        r = run_campaign(campaign, out, scheduler=args.scheduler, workers=args.workers,
                         keep_logs=args.keep_logs, progress=not args.quiet,
                         retry_errors=args.retry_errors)
    except CampaignError as exc:
        print(f"fosmc-link: {exc}", file=sys.stderr)
        return EXIT_MISSION
    except KeyboardInterrupt:
        print("fosmc-link: interrupted; the finished flights are kept: run the same command "
              "again to fly the rest", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"{r.flights} flights ({r.flown} flown now): {r.passed} passed, {r.lost} vehicles "
          f"lost, {r.errors} errors")
    print(f"table: {r.table}")
    plotted = _write_envelope(r.table, None) if args.plot else EXIT_OK
    return EXIT_FLIGHT if r.errors else plotted


def _write_envelope(table: Path, out: Path | None) -> int:
    from fosmc_link.experiment.plots_envelope import EnvelopeError, write_envelope

    try:
        paths = write_envelope(table, out)
    except EnvelopeError as exc:
        print(f"fosmc-link: {exc}", file=sys.stderr)
        return EXIT_MISSION
    print(paths[-1].read_text())
    print("figures: " + ", ".join(str(p) for p in paths[:-1]))
    return EXIT_OK


def _envelope(args: argparse.Namespace) -> int:
    if not args.table.is_file():
        print(f"fosmc-link: campaign table not found: {args.table}", file=sys.stderr)
        return EXIT_MISSION
    return _write_envelope(args.table, args.out)


def add_campaign_commands(sub: Any) -> None:
    """The two commands' parsers, under fosmc-link's subcommands."""
    cam = sub.add_parser("campaign", allow_abbrev=False,
                         help="fly a campaign (a mission over axes of its keys) on Dask")
    cam.add_argument("campaign", type=Path, help="campaign file (TOML)")
    cam.add_argument("--scheduler", help="a Dask scheduler, tcp://HOST:8786 (default: a "
                     "LocalCluster on this machine)")
    cam.add_argument("--workers", type=int, help="LocalCluster workers (default: one per "
                     "core; 0 flies here, one after another, without Dask)")
    cam.add_argument("--out", type=Path, help="folder of the table (default "
                     "runs/<name>-campaign); a rerun into it flies only the missing rows")
    cam.add_argument("--retry-errors", action="store_true", help="in a rerun, fly again "
                     "the rows that ended in an error (a worker lost, a port refused)")
    cam.add_argument("--keep-logs", action="store_true", help="keep each flight's run "
                     "folder under OUT/runs (default: its metrics only)")
    cam.add_argument("--transport", choices=["in-process", "mavlink"],
                     help="overrides the campaign's transport (default in-process)")
    cam.add_argument("--quiet", action="store_true", help="no progress bar")
    cam.add_argument("--plot", action="store_true", help="then draw its envelope into OUT, "
                     "as `fosmc-link envelope OUT/results.parquet` does")
    cam.set_defaults(func=_campaign)
    env = sub.add_parser("envelope", allow_abbrev=False,
                         help="a fault campaign's envelope: max error over (rho, target) per "
                         "controller, and the smallest rho each survived")
    env.add_argument("table", type=Path, help="a campaign's results.parquet")
    env.add_argument("--out", type=Path, help="folder of the figures (default: the table's)")
    env.set_defaults(func=_envelope)
