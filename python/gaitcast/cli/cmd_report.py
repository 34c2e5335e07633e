"""`gaitcast report SESSION`: redraw report.md and the figures from a session log."""
from __future__ import annotations
from gaitcast.online.report import write_report


def register(sub) -> None:
    p = sub.add_parser("report", help="redraw the report and figures of an online session",
                       description="Read SESSION/session.csv and session.json (written by "
                                   "`gaitcast run --log` or `gaitcast demo`) and write report.md, "
                                   "angles.png, latency.png, deadlines.png and summary.json.")
    p.add_argument("session", help="session log folder")
    p.add_argument("--out", help="where to write the report (default: the session folder)")
    p.set_defaults(func=run)


def run(args) -> int:
    s = write_report(args.session, args.out)
    print(f"report: {s['targets']} targets, e2e p50 {s['e2e_p50_ms']:.3f} ms p99 {s['e2e_p99_ms']:.3f} ms, "
          f"lead time {s['lead_time_ms']:.2f} ms, missed deadlines {s['missed_deadlines']}, "
          f"RMSE {s['rmse_online']:.2f} deg -> {args.out or args.session}/report.md")
    return 0
