"""The view in a real browser: Debian's Chromium, headless, through Selenium and its chromedriver,
next to a `gaitcast run --view` session against the simulator. The page's values must be the
session log's at the same moment (within one update); closing, reopening and killing the browser
must not disturb the session; a finished session replays in the same page.

Screenshots are kept in build/test-artifacts/. Skips with a reason where Chromium or Selenium is
absent (scripts/setup.sh installs both on Debian)."""
import json
import math
import os
import shutil
import signal
import time
import urllib.request
from pathlib import Path

import pytest

from view_fixtures import ARTIFACTS, LiveSession, csv_rows, csv_table, gaitcast, read_until
from gaitcast.link.protocol import STATE_NAMES
from gaitcast.view.client import viewers

# Chromium must not talk to anything but this machine's loopback (tests talk only to loopback).
CHROMIUM_FLAGS = ("--headless=new", "--disable-gpu", "--window-size=1500,1180", "--disable-dev-shm-usage",
                  "--no-first-run", "--no-default-browser-check", "--disable-extensions", "--disable-sync",
                  "--disable-background-networking", "--disable-component-update", "--disable-default-apps",
                  "--disable-domain-reliability", "--no-pings", "--disable-client-side-phishing-detection",
                  "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1")
# "Within one update": the server numbers its updates (10 a second). The page's values must be
# the log's rows up to the update it drew, and that update at most one behind the newest the
# server had built just before the page was read (the server itself follows the log within its
# 50 ms flush: test_view_http.py).


def _browser():
    chromium, driver = shutil.which("chromium"), shutil.which("chromedriver")
    if not chromium or not driver:
        pytest.skip("Chromium absent: `apt-get install chromium chromium-driver` (scripts/setup.sh does it on Debian)")
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        pytest.skip("selenium is not installed (pip install -r requirements-dev.txt)")
    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for a in CHROMIUM_FLAGS + (("--no-sandbox",) if os.geteuid() == 0 else ()):   # root: no sandbox
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(executable_path=driver), options=opts)


@pytest.fixture
def browser():
    b = _browser()
    yield b
    try:
        b.quit()
    except Exception:
        pass


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        pytest.skip("Chromium absent: `apt-get install chromium chromium-driver` (scripts/setup.sh does it on Debian)")
    s = LiveSession(tmp_path_factory.mktemp("browser"), seconds=None)   # until the kill test stops it
    s.wait_rows(10)
    yield s
    s.close()


def _wait(browser, js, timeout_s=60.0):     # Chromium starts slowly on a loaded machine
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        v = browser.execute_script(js)
        if v:
            return v
        time.sleep(0.05)
    raise AssertionError(f"the page never satisfied {js!r}; it shows {browser.execute_script(DOM)!r}")


DOM = """const v = (id) => { const e = document.getElementById(id); return e ? e.dataset.value : null; };
return {conn: v('conn'), rows: v('rows'), sent: v('targets-sent'), state: v('device-state'),
        latency: v('latency-latest'), seq: v('latest-seq'), updates: v('updates'), target: v('now-target'),
        emg: document.querySelectorAll('.emg-row').length, time: v('session-time'), render_ms: v('render-ms'),
        drawn: v('update-drawn'), received: v('update-received')};"""


def _total_ms(r: dict) -> float:
    """The row's total latency as latency.stage_ms defines it (end at apply, else rx, else reply)."""
    f = lambda k: float(r[k]) if r.get(k) not in (None, "") else math.nan   # noqa: E731
    end = next((f(k) for k in ("t_apply_us", "t_rx_us", "t_reply_us") if not math.isnan(f(k))), math.nan)
    return (end - f("t_arrival_us")) / 1000.0


def _server_update(url) -> int:
    with urllib.request.urlopen(url + "info", timeout=10) as r:
        return int(json.loads(r.read())["update"])


def _check_against_log(browser, url: str, log: Path) -> dict:
    newest = _server_update(url)
    d = browser.execute_script(DOM)
    table = csv_table(log)
    shown = int(d["rows"])
    assert shown <= len(table)
    assert int(d["drawn"]) >= newest - 1, f"the page drew update {d['drawn']}, the server had {newest}"
    upto = table[:shown]
    assert int(d["sent"]) == sum(r["action"] == "sent" for r in upto)
    last = [r for r in upto if r["seq"] != ""][-1]
    assert int(d["seq"]) == int(last["seq"])
    with_state = [r for r in upto if r["device_state"] != ""]
    assert d["state"] == (STATE_NAMES[int(with_state[-1]["device_state"])] if with_state else "")
    want = _total_ms(last)               # NaN: its telemetry never came (the page shows none)
    assert (d["latency"] == "" and math.isnan(want)) or abs(float(d["latency"]) - want) < 0.002, (d, last)
    assert abs(float(d["target"]) - float(last["angle_deg"])) < 0.006
    return d


def test_the_page_shows_what_the_session_log_says(live, browser):
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    browser.get(live.url)
    _wait(browser, "return document.getElementById('conn').dataset.value === 'live' && "
                   "+document.getElementById('rows').dataset.value > 20 && "
                   "+document.getElementById('updates').dataset.value > 5")    # past the first layout
    seen = [_check_against_log(browser, live.url, live.log)]
    for _ in range(3):
        time.sleep(0.7)
        seen.append(_check_against_log(browser, live.url, live.log))
    assert int(seen[-1]["rows"]) > int(seen[0]["rows"]) and int(seen[-1]["updates"]) > int(seen[0]["updates"])
    assert seen[-1]["state"] == "ACTIVE" and seen[-1]["emg"] == 3       # the fixture's RF, VL, BF
    flags = browser.execute_script("return [...document.querySelectorAll('.emg-row .flags')].map(e => e.dataset.value)")
    assert flags == ["", "", ""]                                        # clean recording: no flag
    browser.save_screenshot(str(ARTIFACTS / "view-live.png"))


def test_tabs_closed_reopened_and_side_by_side(live, browser):
    browser.get(live.url)
    _wait(browser, "return document.getElementById('conn').dataset.value === 'live'")
    first = browser.current_window_handle
    browser.switch_to.new_window("tab")
    browser.get(live.url)                      # a second viewer at the same time
    _wait(browser, "return document.getElementById('conn').dataset.value === 'live'")
    _check_against_log(browser, live.url, live.log)
    browser.close()                            # close that tab ...
    browser.switch_to.window(first)
    browser.get("about:blank")                 # ... and leave the page in the first
    time.sleep(0.5)
    browser.get(live.url)                      # reopen: live again, and current
    _wait(browser, "return document.getElementById('conn').dataset.value === 'live'")
    _check_against_log(browser, live.url, live.log)


def _children(pid: int) -> list[int]:
    """The processes `pid` started (from any of its threads: chromedriver starts Chromium from one)."""
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out += [int(p) for p in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def test_killing_the_browser_mid_session_leaves_the_session_running(live, browser):
    browser.get(live.url)
    _wait(browser, "return document.getElementById('conn').dataset.value === 'live'")
    chrome = _children(browser.service.process.pid)
    assert chrome, "chromedriver started no browser process"
    rows0 = csv_rows(live.log)
    for pid in chrome:                         # the browser this test started, by its id
        os.kill(pid, signal.SIGKILL)
    time.sleep(2.0)
    assert csv_rows(live.log) >= rows0 + 20    # 2 s at 20 targets a second, with room
    res = viewers(live.url, 1, 3.0)[0]         # the view still serves (its rate: test_view_http.py)
    assert res.get("updates", 0) >= 1, res
    rc, out, err = live.stop()
    assert rc == 0, err
    assert "session:" in out and "stopped by signal" in out


def test_a_finished_session_replays_with_a_time_slider(live, browser):
    if live.proc.poll() is None:
        live.stop()
    table = csv_table(live.log)
    p = gaitcast("report", str(live.log), "--view", "127.0.0.1:0")
    try:
        url = read_until(p, r"open (http://\S+)").group(1)
        browser.get(url)
        _wait(browser, "return document.getElementById('conn').dataset.value === 'replay'")
        assert browser.find_element("id", "replay").is_displayed()
        browser.execute_script("const s = document.getElementById('slider'); s.value = s.max; "
                               "s.dispatchEvent(new Event('input'));")
        _wait(browser, "return +document.getElementById('rows').dataset.value === %d" % len(table))
        d = browser.execute_script(DOM)
        assert int(d["sent"]) == sum(r["action"] == "sent" for r in table)
        browser.save_screenshot(str(ARTIFACTS / "view-replay.png"))
        # back to the middle: fewer rows, the same page
        browser.execute_script("const s = document.getElementById('slider'); s.value = s.max / 2; "
                               "s.dispatchEvent(new Event('input'));")
        _wait(browser, "return +document.getElementById('rows').dataset.value < %d" % (len(table) * 0.7))
    finally:
        p.terminate()
        p.communicate(timeout=30)
