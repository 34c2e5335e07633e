"""`gaitcast zero --link can:... --out zero.json`: record the actuator's zero position."""
from __future__ import annotations
from gaitcast.errors import ConfigError
from gaitcast.link import open_link, parse_link_options
from gaitcast.online.zero import record_zero, write_zero


def register(sub) -> None:
    p = sub.add_parser("zero", help="record the CAN actuator's zero position (leg straight)",
                       description="Enter MIT motor mode, check that the expected motor answers, read "
                                   "its position with the leg at --knee-angle (default 0: straight), "
                                   "exit motor mode and write offset_rad to --out; pass the file to "
                                   "gaitcast run --zero. Re-run it after the output was moved while "
                                   "unpowered.")
    p.add_argument("--link", required=True, help="can:slcan:PORT, can:socketcan:CHANNEL or can:virtual")
    p.add_argument("--out", required=True, help="zero file to write (JSON)")
    p.add_argument("--knee-angle", type=float, default=0.0, help="the knee's angle now, degrees")
    p.add_argument("--link-option", action="append", default=[], metavar="KEY=VALUE",
                   help="link option (profile=cubemars_v3, motor_id=2, gear_ratio=...)")
    p.set_defaults(func=run)


def run(args) -> int:

    if not args.link.startswith("can:"):
        raise ConfigError(f"gaitcast zero works on CAN MIT motors (got {args.link!r}); a UART device "
                          "keeps its zero in its own firmware: zero it there")
    opts = parse_link_options(args.link_option)
    opts.pop("offset_rad", None)   # measured, not given
    with open_link(args.link, **opts) as link:
        rec = record_zero(link, args.knee_angle)
    write_zero(args.out, rec)
    print(f"zero: motor {rec['motor_id']} at {rec['motor_position_rad']:.4f} rad = knee "
          f"{args.knee_angle:g} deg; offset_rad {rec['offset_rad']:.6f} written to {args.out}")
    return 0
