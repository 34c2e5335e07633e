"""Start the view for a session: bind the address here (a port in use is an error before anything
starts), then serve from a process of its own, so the view never holds the session's GIL.

The child is `python -m gaitcast.view serve --fd N DIR`: it inherits the bound socket, lowers its
priority (nice 10, SCHED_OTHER) and keeps off the CPU the session pins its loop to (the last one).
"""
from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from gaitcast.errors import ConfigError
from gaitcast.view.address import bind, parse_address, public_warning, url_of
from gaitcast.view.server import LiveState, ViewServer

class ViewProcess:
    """The live view of `folder` in a process of its own, on an already bound socket."""

    def __init__(self, folder, sock: socket.socket):
        self.folder, self.url = Path(folder), url_of(sock)
        fd = sock.fileno()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "gaitcast.view", "serve", "--fd", str(fd), str(self.folder)],
            pass_fds=(fd,), stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=None)
        sock.close()                       # the child holds it now
        self._wait_ready(20.0)

    def _wait_ready(self, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        line = b""
        while time.monotonic() < end and not line.endswith(b"\n"):
            r, _, _ = select.select([self.proc.stdout], [], [], 0.2)
            if r:
                ch = os.read(self.proc.stdout.fileno(), 256)
                if not ch:
                    break
                line += ch
        if not line.startswith(b"ready"):
            self.stop()
            raise ConfigError(f"the view server did not start ({line.decode(errors='replace').strip() or 'no answer'}); "
                              "run without --view, or see the error above")

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout:
            self.proc.stdout.close()


def start_view(folder, spec, public: bool = False, print_fn=print, flag: str = "--view") -> ViewProcess:
    """Bind `spec` ([HOST:]PORT), print where to open it, serve `folder` from a child process."""
    host, port = parse_address(spec, public, flag)
    sock = bind(host, port, flag)
    warn = public_warning(host)
    if warn:
        print_fn(warn)
    v = ViewProcess(folder, sock)
    print_fn(f"view: open {v.url} in a browser (live, 10 updates/s; several tabs may watch)")
    return v


def serve_child(fd: int, folder) -> int:
    """The child's side: keep out of the session's way, then serve until terminated."""
    try:
        os.nice(10)
        cpus = sorted(os.sched_getaffinity(0))
        if len(cpus) >= 2:
            os.sched_setaffinity(0, set(cpus[:-1]))     # the session's loop takes the last CPU
    except (AttributeError, OSError):
        pass
    sock = socket.socket(fileno=fd)
    srv = ViewServer(LiveState(folder), sock)
    signal.signal(signal.SIGINT, signal.SIG_IGN)    # Ctrl-C is the session's; it stops the view after
    parent = os.getppid()

    def orphaned():          # the session's process died without stopping the view: stop too
        while not srv.stopping.wait(1.0):
            if os.getppid() != parent:
                os.kill(os.getpid(), signal.SIGTERM)
                return

    threading.Thread(target=orphaned, name="gaitcast-view-parent", daemon=True).start()
    os.write(1, b"ready " + url_of(sock).encode() + b"\n")
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    srv.serve_until_stopped()
    return 0
