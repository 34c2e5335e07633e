"""`python -m gaitcast.view serve --fd N DIR`: the view's own process (started by launch.py)."""
import argparse
import sys

from gaitcast.view.launch import serve_child


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m gaitcast.view")
    sub = p.add_subparsers(dest="cmd", required=True)
    s = sub.add_parser("serve", help="serve the live view of DIR on an inherited, bound socket")
    s.add_argument("--fd", type=int, required=True)
    s.add_argument("folder")
    a = p.parse_args(argv)
    return serve_child(a.fd, a.folder)


if __name__ == "__main__":
    sys.exit(main())
