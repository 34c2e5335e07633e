"""The view's server over plain HTTP, next to a real `gaitcast run --view` session against the
simulator: several viewers, a stuck viewer, junk from clients, a port in use, a public address."""
import json
import socket
import threading
import time
import urllib.error
import urllib.request
from urllib.parse import urlsplit

import pytest

from view_fixtures import BUNDLE, LiveSession, csv_rows, gaitcast, need_runtime
from gaitcast.view.client import open_stream, read_events, viewers
from gaitcast.view.server import UPDATE_S


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    s = LiveSession(tmp_path_factory.mktemp("live"), seconds=None)   # runs until the module is done
    s.wait_rows(10)
    yield s
    s.close()


def _get(url, path):
    with urllib.request.urlopen(url.rstrip("/") + path, timeout=10) as r:
        return r.status, r.headers.get("Content-Type"), r.read()


def _raw(url, data: bytes, read=True) -> bytes:
    u = urlsplit(url)
    with socket.create_connection((u.hostname, u.port), timeout=10) as s:
        s.sendall(data)
        if not read:
            return b""
        s.shutdown(socket.SHUT_WR)
        out = b""
        while True:
            try:
                chunk = s.recv(65536)
            except socket.timeout:
                break
            if not chunk:
                break
            out += chunk
        return out


def test_the_page_and_its_assets_are_served_from_the_package(live):
    st, ct, body = _get(live.url, "/")
    assert st == 200 and ct.startswith("text/html") and b'id="targets-sent"' in body
    for path in ("/view.js", "/view.css"):
        st, _, body = _get(live.url, path)
        assert st == 200 and len(body) > 1000
    # nothing from a CDN or anywhere else: every src/href is one of the server's own paths
    page = _get(live.url, "/")[2].decode()
    assert "http://" not in page and "https://" not in page and "//" not in page.replace("<!--", "")
    assert b"http" not in _get(live.url, "/view.js")[2].replace(b"http.server", b"")


def test_several_viewers_each_get_updates_with_new_rows(live):
    assert UPDATE_S <= 0.1                     # the design rate: 10 updates a second
    got = [[] for _ in range(3)]

    def one(i):
        s = open_stream(live.url)
        read_events(s, time.monotonic() + 3.0, on_event=got[i].append)
        s.close()

    ts = [threading.Thread(target=one, args=(i,)) for i in range(3)]
    for t in ts:
        t.start()
    for t in ts:
        t.join(20)
    for g in got:
        # 3 s at 10/s is 30; half that is a broken server, not a loaded machine
        assert len(g) >= 15, len(g)
        assert g[-1]["rows"] > g[0]["rows"] and g[-1]["counts"]["sent"] > g[0]["counts"]["sent"]
        assert g[-1]["mode"] == "live" and g[-1]["started"]
    print("updates per viewer in 3 s:", [len(g) for g in got])


def test_a_stuck_viewer_neither_blocks_the_others_nor_the_session(live):
    stuck = open_stream(live.url)
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)   # never read: its buffers fill
    try:
        rows0, t0 = csv_rows(live.log), time.monotonic()
        res = viewers(live.url, 1, 3.0)[0]
        rows1, dt = csv_rows(live.log), time.monotonic() - t0
    finally:
        stuck.close()
    assert res.get("updates", 0) >= 15, res
    # the session kept its 20 targets a second while one viewer was stuck (half of it: no doubt)
    assert rows1 - rows0 >= 0.5 * 20 * dt, (rows0, rows1, dt)


def test_junk_from_clients_is_ignored(live):
    assert b"400" in _raw(live.url, b"\x00\xff garbage \r\n\r\n")      # Bad request, not a crash
    assert b" 405 " in _raw(live.url, b"POST /stream HTTP/1.1\r\nContent-Length: 5\r\n\r\nhello")
    assert b" 404 " in _raw(live.url, b"GET /../../etc/passwd HTTP/1.0\r\n\r\n")
    assert b" 404 " in _raw(live.url, b"GET /session.csv HTTP/1.0\r\n\r\n")
    r = _raw(live.url, b"GET /x HTTP/1.0\r\nX-Long: " + b"a" * 70000 + b"\r\n\r\n")
    assert r == b"" or r.split(b"\r\n", 1)[0].split(b" ")[1] in (b"400", b"431", b"404")
    st, _, body = _get(live.url, "/snapshot?t=nonsense&evil=%00")
    assert st == 200 and json.loads(body)["mode"] == "live"
    with pytest.raises(urllib.error.HTTPError) as e:
        urllib.request.urlopen(urllib.request.Request(live.url + "info", data=b"{}", method="PUT"), timeout=10)
    assert e.value.code == 405
    # a client that connects and sends nothing (held open) and a half request do not stop service
    addr = (urlsplit(live.url).hostname, urlsplit(live.url).port)
    idle = socket.create_connection(addr)
    half = socket.create_connection(addr)
    half.sendall(b"GET /stream HTT")
    try:
        res = viewers(live.url, 2, 2.0)
        assert all(r.get("updates", 0) >= 10 for r in res), res
    finally:
        idle.close()
        half.close()


def test_a_port_in_use_is_an_error_before_the_session_starts(tmp_path):
    need_runtime()
    busy = socket.socket()
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    port = busy.getsockname()[1]
    try:
        p = gaitcast("run", "--bundle", str(BUNDLE), "--source", "replay:/nonexistent", "--sink", "none",
                     "--log", str(tmp_path / "s"), "--view", str(port))
        out, err = p.communicate(timeout=60)
    finally:
        busy.close()
    assert p.returncode == 2
    assert f"port {port} on 127.0.0.1 is already in use" in err and "pick another port" in err
    assert not (tmp_path / "s" / "session.csv").exists()      # nothing started


def test_another_address_needs_the_public_flag(tmp_path):
    need_runtime()
    p = gaitcast("run", "--bundle", str(BUNDLE), "--source", "replay:/nonexistent", "--sink", "none",
                 "--log", str(tmp_path / "s"), "--view", "0.0.0.0:0")
    out, err = p.communicate(timeout=60)
    assert p.returncode == 2 and "--view-public" in err and "ssh -L" in err
    from gaitcast.view.launch import parse_address, public_warning

    assert parse_address("0.0.0.0:0", public=True) == ("0.0.0.0", 0)
    assert "reachable from the network" in public_warning("0.0.0.0")
    assert parse_address("8000") == ("127.0.0.1", 8000) and public_warning("127.0.0.1") is None


def test_gaitcast_view_follows_a_session_another_process_writes(live):
    from view_fixtures import read_until

    p = gaitcast("view", str(live.log), "--port", "127.0.0.1:0")
    try:
        url = read_until(p, r"view: open (http://\S+)").group(1)
        got, enough = [], threading.Event()

        def on(e):
            got.append(e)
            if len(got) >= 10:
                enough.set()

        s = open_stream(url)
        read_events(s, time.monotonic() + 30.0, on_event=on, stop=enough)   # its first read is the whole log
        s.close()
        assert len(got) >= 10 and got[-1]["rows"] > got[0]["rows"] > 0
        # what it shows is the session log's: the targets sent among the rows it has read
        from view_fixtures import csv_table

        last = got[-1]
        assert last["counts"]["sent"] == sum(r["action"] == "sent" for r in csv_table(live.log)[:last["rows"]])
    finally:
        p.terminate()
        p.communicate(timeout=30)
    assert p.returncode == 0
