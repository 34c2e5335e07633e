"""The view's web server: Python's http.server with a thread per client, Server-Sent Events.

Standard library only: the same server runs next to `gaitcast run`, `gaitcast view` on a board
(nothing to install there) and the tests, and a lab has a handful of viewers, not thousands.

One broadcaster thread builds the page's state 10 times a second and keeps only the newest, as
bytes; each client's thread sends whatever is newest when its socket is free again, so a slow
viewer skips updates and no one waits for it. The server reads only request lines and headers:
a body, unknown paths and unknown parameters are ignored (404/405), and a client that sends
nothing is dropped after `CLIENT_TIMEOUT_S`.
"""
from __future__ import annotations

import bisect
import json
import math
import signal
import socket
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from urllib.parse import parse_qs, urlsplit

from gaitcast.online.errors import SessionLogError
from gaitcast.online.session_log import CSV_NAME
from gaitcast.view.emg import EmgStore
from gaitcast.view.follow import SessionFollower
from gaitcast.view.snapshot import build, row_time, t0_of

UPDATE_S = 0.1              # 10 updates a second
CLIENT_TIMEOUT_S = 10.0     # a viewer whose socket takes no data for this long is dropped
MAX_CLIENTS = 16
SEND_BUFFER = 64 * 1024     # bytes the kernel may queue for one viewer (an update is ~10-30 kB)
ASSETS = {"/": ("index.html", "text/html; charset=utf-8"),
          "/view.js": ("view.js", "text/javascript; charset=utf-8"),
          "/view.css": ("view.css", "text/css; charset=utf-8")}


def _asset(name: str) -> bytes:
    return (resources.files("gaitcast.view") / "assets" / name).read_bytes()


def _dumps(obj) -> bytes:
    return json.dumps(obj, separators=(",", ":"), allow_nan=False, default=str).encode()


class _Follow:
    """A follower with its sEMG store, created once session.json tells the channels."""

    def __init__(self, folder):
        self.f = SessionFollower(folder)
        self.emg = None
        self.f.emg_sink = self._emg

    def _emg(self, start, t_us, x):
        if self.emg is None:
            d, m = self.f.meta.get("emg_log") or {}, self.f.meta
            self.emg = EmgStore(len(d.get("channels", [])), float(d.get("fs_hz") or m.get("fs_hz") or 1000.0),
                                float(m.get("speed", 1.0) or 1.0), m.get("quality"))
        self.emg.add(start, t_us, x)

    def poll(self):
        self.f.poll()     # a rewritten CSV (apply times merged at the end) is read again whole


class LiveState:
    """Follows a session folder; `update()` builds the newest state for the broadcaster."""

    mode = "live"

    def __init__(self, folder):
        self.follow = _Follow(folder)

    def update(self) -> dict:
        self.follow.poll()
        return build(self.follow.f, self.follow.emg, "live")

    def info(self) -> dict:
        return {"mode": "live", "session": str(self.follow.f.folder), "update_s": UPDATE_S}


class ReplayState:
    """A finished session, read once; `at(t_s)` is what the live page showed at that moment."""

    mode = "replay"

    def __init__(self, folder):
        self.follow = _Follow(folder)
        if not (self.follow.f.folder / CSV_NAME).is_file():
            raise SessionLogError(f"{self.follow.f.folder / CSV_NAME} not found: pass the folder that "
                                  "`gaitcast run --log DIR` or `gaitcast demo` wrote")
        self.follow.poll()
        self.follow.poll()        # meta first, then the sEMG log that needs its channels
        f = self.follow.f
        # Rows in the order the session knew them (a finished log is sorted by ready time; a
        # killed session's by when each row was finished): the slider shows rows up to its time.
        keys = [row_time(f.rows.num, i) for i in range(len(f.rows))]
        keys = [k if k == k else -1.0 for k in keys]
        order = sorted(range(len(keys)), key=keys.__getitem__)
        if order != list(range(len(keys))):
            f.rows.reorder(order)
        self._keys = [keys[i] for i in order]
        self.t0 = t0_of(f, self.follow.emg)
        ends = [k for k in self._keys if k == k] + ([self.follow.emg.t_us[-1]] if self.follow.emg else [])
        self.t_end = max(ends) if ends else self.t0
        self._lock = threading.Lock()   # the stores are read by one request at a time

    def at(self, t_s: float) -> dict:
        if self.t0 is None:
            return build(self.follow.f, self.follow.emg, "replay", n_rows=0, t_us=0.0)
        t_us = self.t0 + min(max(t_s, 0.0), (self.t_end - self.t0) / 1e6) * 1e6
        n = bisect.bisect_right(self._keys, t_us)
        with self._lock:
            return build(self.follow.f, self.follow.emg, "replay", n_rows=n, t_us=t_us, t0_us=self.t0)

    def info(self) -> dict:
        dur = 0.0 if self.t0 is None else (self.t_end - self.t0) / 1e6
        return {"mode": "replay", "session": str(self.follow.f.folder), "duration_s": math.ceil(dur * 1000) / 1000,
                "update_s": UPDATE_S}


class _Handler(BaseHTTPRequestHandler):
    server_version = "gaitcast-view"
    timeout = CLIENT_TIMEOUT_S

    def log_message(self, *args):       # no access log on the session's terminal
        pass

    def do_GET(self):
        url = urlsplit(self.path)
        srv: ViewServer = self.server
        if url.path in ASSETS:
            name, ctype = ASSETS[url.path]
            return self._send(HTTPStatus.OK, _asset(name), ctype)
        if url.path == "/info":
            info = {**srv.state.info(), **({"update": srv.latest()[0]} if srv.state.mode == "live" else {})}
            return self._send(HTTPStatus.OK, _dumps(info), "application/json")
        if url.path == "/snapshot":
            if srv.state.mode == "replay":
                t = _float(parse_qs(url.query).get("t", ["0"])[0])
                return self._send(HTTPStatus.OK, _dumps(srv.state.at(t)), "application/json")
            return self._send(HTTPStatus.OK, srv.latest()[1] or b"{}", "application/json")
        if url.path == "/stream" and srv.state.mode == "live":
            return self._stream()
        self._send(HTTPStatus.NOT_FOUND, b"not found\n", "text/plain")

    def do_HEAD(self):
        self._send(HTTPStatus.METHOD_NOT_ALLOWED, b"", "text/plain")

    def _not_allowed(self):
        self.close_connection = True     # a body, if any, is never read
        self._send(HTTPStatus.METHOD_NOT_ALLOWED, b"the view only answers GET\n", "text/plain")

    do_POST = do_PUT = do_DELETE = do_PATCH = do_OPTIONS = _not_allowed

    def _send(self, code, body: bytes, ctype: str):
        try:
            self.send_response(code)
            self.send_header("Content-Type", ctype)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            if self.command != "HEAD":
                self.wfile.write(body)
        except OSError:
            pass

    def _stream(self):
        srv: ViewServer = self.server
        if not srv.client_joined():
            return self._send(HTTPStatus.SERVICE_UNAVAILABLE, b"too many viewers\n", "text/plain")
        try:
            # A small send buffer: a viewer that falls behind blocks this thread (and skips
            # updates) after about one update, instead of the kernel queueing seconds of them.
            self.connection.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, SEND_BUFFER)
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Accel-Buffering", "no")
            self.end_headers()
            self.wfile.write(b"retry: 1000\n\n")
            self.wfile.flush()
            sent, last_write = -1, time.monotonic()
            while not srv.stopping.is_set():
                seq, body = srv.wait_newer(sent, 1.0)
                if seq != sent and body is not None:
                    self.wfile.write(b"id: %d\ndata: %s\n\n" % (seq, body))
                    sent, last_write = seq, time.monotonic()
                elif time.monotonic() - last_write > 2.0:
                    self.wfile.write(b": keep-alive\n\n")      # finds a closed tab
                    last_write = time.monotonic()
                else:
                    continue
                self.wfile.flush()
                srv.sent_updates += 1
        except OSError:
            pass                               # the tab was closed, or too slow: drop it
        finally:
            srv.client_left()


def _float(s: str) -> float:
    try:
        v = float(s)
    except ValueError:
        return 0.0
    return v if math.isfinite(v) else 0.0


class ViewServer(ThreadingHTTPServer):
    daemon_threads = True
    request_queue_size = 16

    def __init__(self, state, sock: socket.socket):
        super().__init__(sock.getsockname()[:2], _Handler, bind_and_activate=False)
        self.socket.close()
        self.socket = sock
        self.server_address = sock.getsockname()[:2]
        self.state = state
        self.stopping = threading.Event()
        self._cond = threading.Condition()
        self._seq, self._body = 0, None
        self._clients = 0
        self.sent_updates = 0
        self.update_errors = 0

    @property
    def url(self) -> str:
        host, port = self.server_address[:2]
        return f"http://{host}:{port}/"

    # ---- the newest state, shared by every client
    def latest(self):
        with self._cond:
            return self._seq, self._body

    def wait_newer(self, seen: int, timeout: float):
        with self._cond:
            if self._seq == seen:
                self._cond.wait(timeout)
            return self._seq, self._body

    def client_joined(self) -> bool:
        with self._cond:
            if self._clients >= MAX_CLIENTS:
                return False
            self._clients += 1
            return True

    def client_left(self) -> None:
        with self._cond:
            self._clients -= 1

    @property
    def clients(self) -> int:
        return self._clients

    def _broadcast(self) -> None:
        nxt = time.monotonic()
        while not self.stopping.is_set():
            try:
                body = _dumps(self.state.update())
            except Exception as exc:   # a half-written file must not end the view
                self.update_errors += 1
                body = _dumps({"mode": "live", "error": f"{type(exc).__name__}: {exc}"})
            with self._cond:
                self._seq += 1
                self._body = b'{"update":%d,' % self._seq + body[1:]     # the page shows which
                self._cond.notify_all()
            nxt += UPDATE_S
            self.stopping.wait(max(0.0, nxt - time.monotonic()))
            nxt = max(nxt, time.monotonic() - UPDATE_S)

    def run(self) -> None:
        """Serve until `stop()` (or KeyboardInterrupt)."""
        if self.state.mode == "live":
            threading.Thread(target=self._broadcast, name="gaitcast-view-broadcast", daemon=True).start()
        try:
            self.serve_forever(poll_interval=0.2)
        finally:
            self.stopping.set()
            with self._cond:
                self._cond.notify_all()

    def stop(self) -> None:
        self.stopping.set()
        self.shutdown()

    def serve_until_stopped(self) -> None:
        """Serve until Ctrl-C or SIGTERM (both end it cleanly, exit status 0)."""
        def _term(*_):
            raise KeyboardInterrupt

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, _term)
        try:
            self.run()
        except KeyboardInterrupt:
            pass
