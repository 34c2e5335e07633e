"""The view's command-line options, shared by run, demo, view and report."""
from __future__ import annotations

from gaitcast.view.address import DEFAULT_PORT


def add_public_flag(p) -> None:
    p.add_argument("--view-public", action="store_true",
                   help="allow --view/--port on an address other than 127.0.0.1 (reachable from the "
                        "network, no authentication; prints a warning). Prefer `ssh -L` to a loopback port")


def add_view_option(p, optional_port: bool, what: str) -> None:
    kw = dict(nargs="?", const=str(DEFAULT_PORT)) if optional_port else {}
    p.add_argument("--view", metavar="[HOST:]PORT", **kw,
                   help=f"{what} in a web page on http://127.0.0.1:PORT/ (default port {DEFAULT_PORT}; "
                        "0 picks a free one; docs/online.md \"The live view\")")
    add_public_flag(p)
