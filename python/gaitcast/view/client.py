"""A minimal Server-Sent Events client for the view (what a browser's EventSource does): the
bench's simulated viewers and the tests use it. Loopback only, like everything here.

`python -m gaitcast.view.client URL N SECONDS` opens N streams in this process and prints one JSON
line of what each received; `--slow` stops reading (a stuck tab) after the first update.
"""
from __future__ import annotations

import json
import socket
import sys
import threading
import time
from urllib.parse import urlsplit


def open_stream(url: str, timeout_s: float = 5.0) -> socket.socket:
    u = urlsplit(url)
    s = socket.create_connection((u.hostname, u.port or 80), timeout=timeout_s)
    s.sendall(f"GET /stream HTTP/1.1\r\nHost: {u.hostname}\r\nAccept: text/event-stream\r\n\r\n".encode())
    return s


def read_events(sock: socket.socket, until: float, on_event=None, stop=None) -> int:
    """Read events until host time `until` (time.monotonic) or `stop` is set; returns how many."""
    buf, n, header_done = b"", 0, False
    while time.monotonic() < until and not (stop and stop.is_set()):
        sock.settimeout(max(0.05, min(1.0, until - time.monotonic())))
        try:
            chunk = sock.recv(65536)
        except socket.timeout:
            continue
        if not chunk:
            break
        buf += chunk
        if not header_done:
            if b"\r\n\r\n" not in buf:
                continue
            head, buf = buf.split(b"\r\n\r\n", 1)
            if b" 200 " not in head.split(b"\r\n", 1)[0]:
                raise ConnectionError(head.split(b"\r\n", 1)[0].decode(errors="replace"))
            header_done = True
        while b"\n\n" in buf:
            ev, buf = buf.split(b"\n\n", 1)
            data = b"".join(ln[6:] for ln in ev.split(b"\n") if ln.startswith(b"data: "))
            if data:
                n += 1
                if on_event is not None:
                    on_event(json.loads(data))
    return n


def viewers(url: str, n: int, seconds: float, slow: int = 0) -> list[dict]:
    """n readers (of which `slow` stop reading after their first update) for `seconds`."""
    out = [{} for _ in range(n)]

    def one(i):
        t0 = time.monotonic()
        try:
            s = open_stream(url)
            if i < slow:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
                time.sleep(seconds)            # a stuck tab: never reads
                out[i] = {"slow": True}
            else:
                got = read_events(s, t0 + seconds)
                out[i] = {"updates": got, "per_s": got / max(1e-9, time.monotonic() - t0)}
            s.close()
        except OSError as exc:
            out[i] = {"error": str(exc)}

    ts = [threading.Thread(target=one, args=(i,), daemon=True) for i in range(n)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(seconds + 10)
    return out


if __name__ == "__main__":
    args = [a for a in sys.argv[1:] if not a.startswith("--")]
    slow = 1 if "--slow" in sys.argv else 0
    print(json.dumps(viewers(args[0], int(args[1]), float(args[2]), slow=slow)), flush=True)
