"""`ftismc live`: a real-time run in Meshcat with sliders for the human force."""

from __future__ import annotations

import argparse

from ftismc_drake.cli.common import add_scenario_arguments, scenario_from_args
from ftismc_drake.station.diagram import resolve_controller


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--controller", default="ftismc_ctc", help="controller name (default ftismc_ctc)")
    parser.add_argument("--duration", type=float, default=None, help="simulated time, s (default: the scenario's)")
    parser.add_argument("--realtime-rate", type=float, default=1.0, help="simulated s per wall-clock s (default 1)")
    parser.add_argument("--screenshot", default=None, metavar="FILE.png",
                        help="after --screenshot-at s, save a headless-Chromium screenshot of the page")
    parser.add_argument("--screenshot-at", type=float, default=3.0, help="simulated time of the screenshot, s")
    parser.add_argument("--force", default=None, metavar="FX,FZ",
                        help="initial slider values, N per task axis (e.g. 8,-4)")


def main(args: argparse.Namespace) -> int:
    from ftismc_drake.studies.live import LiveSession, screenshot  # Meshcat only when used

    name = resolve_controller(args.controller)
    scenario = scenario_from_args(args)
    session = LiveSession(scenario, name, realtime_rate=args.realtime_rate)
    if args.force:
        session.set_force([float(v) for v in args.force.split(",")])
    print(f"ftismc live: open {session.meshcat.web_url()} (sliders: {', '.join(session.slider_names)}); "
          f"Ctrl-C ends", flush=True)
    end = session.scenario.duration
    shot_pending = bool(args.screenshot)
    while session.time < end:
        session.advance(min(0.1, end - session.time))
        if shot_pending and session.time >= args.screenshot_at:
            print(f"screenshot -> {screenshot(session.meshcat.web_url(), args.screenshot)}", flush=True)
            shot_pending = False
    return 0
