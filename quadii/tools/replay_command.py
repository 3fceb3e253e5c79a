"""``quadii replay LOG``: re-run the controller on a logged flight, or serve its frames (``--serve``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from quadii.tools.replay import ReplayError, replay, write_what_if


def add_replay_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    rp = sub.add_parser("replay", help="re-run the controller on a flight log (bit-identical check, what-if), "
                                       "or --serve its MAVLink frames to a ground station")
    rp.add_argument("log", help="a flight log written by quadii fly (.mcap)")
    rp.add_argument("--config", help="what-if: a controller file to use instead of the logged one")
    rp.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                    help="what-if: change one controller setting, e.g. position.k_p=[5,5,50] or "
                         "position.law=nominal (repeatable)")
    rp.add_argument("-o", "--output", help="what-if log path (default: <log>.whatif.mcap beside the log)")
    rp.add_argument("--check-internals", action="store_true", help="also compare the law's u with the log")
    try:
        from quadii.tools.serve_replay import add_serve_arguments
    except ImportError:   # pragma: no cover - the link replay lives in its own module
        pass
    else:
        add_serve_arguments(rp)
    rp.set_defaults(func=run_replay)


def run_replay(args: argparse.Namespace) -> int:
    if getattr(args, "serve", None):
        from quadii.tools.serve_replay import run_serve

        code: int = run_serve(args)
        return code
    log = Path(args.log)
    what_if = bool(args.set) or args.config is not None
    result = replay(log, overrides=args.set, config_file=args.config, keep_outputs=what_if,
                    check_internals=args.check_internals)
    rate = result.frames / (result.wall_s + result.read_s) if result.wall_s + result.read_s > 0 else 0.0
    print(f"replayed {result.frames} telemetry frames of {log} ({rate:,.0f} frames/s; "
          f"{result.compared} setpoints compared)")
    if what_if:
        out = Path(args.output) if args.output else log.with_suffix(".whatif.mcap")
        changes = ", ".join(args.set) + (f" config {args.config}" if args.config else "")
        write_what_if(log, out, result, changes)
        print(f"what-if ({changes.strip()}): the telemetry is the logged flight's, fixed; the vehicle was not "
              "re-simulated, so this shows what the other controller would have commanded on the same inputs")
        print(f"  {result.mismatches} of {result.compared} setpoints differ from the flight's; largest "
              f"difference {result.max_abs_diff:.3g}")
        print(f"  wrote {out}")
        return 0
    if result.identical:
        print("bit-identical: every replayed setpoint equals the logged one")
        return 0
    print(f"DIFFERENT: {result.mismatches} of {result.compared} setpoints differ; largest difference "
          f"{result.max_abs_diff:.3g}, first at t = {result.first_mismatch_t} s "
          "(another software version, or the log was not written by this configuration)")
    return 1


__all__ = ["ReplayError", "add_replay_parser", "run_replay"]
