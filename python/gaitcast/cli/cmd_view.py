"""`gaitcast view SESSION_DIR`: the live view of a session another process is writing."""
from __future__ import annotations

from gaitcast.view.address import DEFAULT_PORT, bind, parse_address, public_warning, url_of
from gaitcast.view.cli_args import add_public_flag
from gaitcast.view.server import LiveState, ViewServer


def register(sub) -> None:
    p = sub.add_parser("view", help="watch a running session (another process's log) in a web page",
                       description="Serve the live view of SESSION_DIR (written by `gaitcast run --log`, "
                                   "`gaitcast demo` or gaitcast-rt) by following its log as it grows, "
                                   "until Ctrl-C. On a board, run it there and open the page through "
                                   "`ssh -L PORT:127.0.0.1:PORT board` (docs/online.md).")
    p.add_argument("session", help="session log folder (it may not exist yet: the page waits)")
    p.add_argument("--port", default=str(DEFAULT_PORT), metavar="[HOST:]PORT",
                   help=f"where to serve (default 127.0.0.1:{DEFAULT_PORT}; 0 picks a free port)")
    add_public_flag(p)
    p.set_defaults(func=run)


def run(args) -> int:
    host, port = parse_address(args.port, args.view_public, "--port")
    sock = bind(host, port, "--port")
    if public_warning(host):
        print(public_warning(host), flush=True)
    srv = ViewServer(LiveState(args.session), sock)
    print(f"view: open {url_of(sock)} in a browser (following {args.session}; Ctrl-C to stop)", flush=True)
    srv.serve_until_stopped()
    return 0
