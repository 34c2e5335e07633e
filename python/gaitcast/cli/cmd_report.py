"""`gaitcast report SESSION`: redraw report.md and the figures from a session log, or replay it
in the view's page (`--view`)."""
from __future__ import annotations

from gaitcast.online.report import write_report
from gaitcast.view.address import bind, parse_address, public_warning, url_of
from gaitcast.view.cli_args import add_view_option
from gaitcast.view.server import ReplayState, ViewServer


def register(sub) -> None:
    p = sub.add_parser("report", help="redraw the report and figures of an online session",
                       description="Read SESSION/session.csv and session.json (written by "
                                   "`gaitcast run --log` or `gaitcast demo`) and write report.md, "
                                   "angles.png, latency.png, deadlines.png and summary.json. With "
                                   "--view, replay the session in the live view's page instead, with "
                                   "a time slider, until Ctrl-C.")
    p.add_argument("session", help="session log folder")
    p.add_argument("--out", help="where to write the report (default: the session folder)")
    add_view_option(p, optional_port=True, what="replay the finished session")
    p.set_defaults(func=run)


def run(args) -> int:
    if args.view is not None:
        return _replay(args)
    s = write_report(args.session, args.out)
    print(f"report: {s['targets']} targets, e2e p50 {s['e2e_p50_ms']:.3f} ms p99 {s['e2e_p99_ms']:.3f} ms, "
          f"lead time {s['lead_time_ms']:.2f} ms, missed deadlines {s['missed_deadlines']}, "
          f"RMSE {s['rmse_online']:.2f} deg -> {args.out or args.session}/report.md")
    return 0


def _replay(args) -> int:
    host, port = parse_address(args.view, args.view_public)
    state = ReplayState(args.session)          # a bad folder fails before the port is taken
    sock = bind(host, port)
    if public_warning(host):
        print(public_warning(host), flush=True)
    srv = ViewServer(state, sock)
    print(f"view: replay of {args.session} ({state.info()['duration_s']:.1f} s): open {url_of(sock)} "
          "in a browser (Ctrl-C to stop)", flush=True)
    srv.serve_until_stopped()
    return 0
