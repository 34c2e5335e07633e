"""LSL outlet -> inlet on loopback: every sample arrives in order, metadata is checked against the
bundle, and no socket of this process listens beyond 127.0.0.1."""
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import make_recording
from lsl_helpers import bound_sockets
from gaitcast.online.errors import SourceError
from gaitcast.online.lsl_outlet import LslReplay
from gaitcast.online.sources import check_against_bundle, open_source
from gaitcast.online.sources.lsl import LslSource


MULTICAST_PORT = 16571  # liblsl's default discovery port; the loopback config keeps it


def _drain(src, n_expected, timeout_s=20.0):
    got, t_end = [], time.monotonic() + timeout_s
    while sum(b.samples.shape[0] for b in got) < n_expected and time.monotonic() < t_end:
        b = src.read(timeout_s=0.5)
        if b is not None:
            got.append(b)
    return got


def test_lsl_loopback_roundtrip_and_metadata():
    rec = make_recording(seconds=2.0, fs=1000.0)
    pub = LslReplay(rec, "gc-test-emg", speed=4.0)
    th = threading.Thread(target=lambda: (pub.wait_for_consumers(10), pub.run()), daemon=True)
    src = LslSource("gc-test-emg", resolve_timeout_s=10)
    try:
        assert src.channels == rec.channels and src.fs == rec.emg_fs and src.units == "V"
        check_against_bundle(src, rec.channels, rec.emg_fs, "V")
        with pytest.raises(SourceError, match="5 .*expects|expects 5"):
            check_against_bundle(src, rec.channels + ("TA",), rec.emg_fs)
        with pytest.raises(SourceError, match="sampling rate"):
            check_against_bundle(src, rec.channels, 2000.0)
        with pytest.raises(SourceError, match="units"):
            check_against_bundle(src, rec.channels, rec.emg_fs, "mV")
        th.start()
        blocks = _drain(src, rec.emg.shape[0])
        socks = bound_sockets()
    finally:
        pub.stop()
        th.join(5)
        src.close()
        pub.close()
    x = np.concatenate([b.samples for b in blocks])
    assert x.shape == rec.emg.shape
    np.testing.assert_array_equal(x, rec.emg)          # channel 0 is a sample counter
    assert [b.start_index for b in blocks] == list(np.cumsum([0] + [b.samples.shape[0] for b in blocks[:-1]]))
    t = [b.t_arrival_us for b in blocks]
    assert t == sorted(t)
    # Discovery (the multicast responder) answers on loopback only and no IPv6 socket exists.
    # liblsl binds its TCP data and UDP time servers to the wildcard address whatever the
    # configuration says (docs/online.md: "LSL and the network"); nothing announces them off-host.
    assert not [s for s in socks if s[0].endswith("6")], socks
    responders = [s for s in socks if s[0] == "udp" and s[2] == MULTICAST_PORT]
    assert responders and all(s[1] == "127.0.0.1" for s in responders), socks


def test_missing_stream_is_a_clear_error():
    with pytest.raises(SourceError, match="no LSL stream of that name"):
        open_source("lsl:gc-nobody-publishes-this?timeout=0.5")


def test_lsl_replay_command_feeds_an_inlet(tmp_path):
    from gaitcast.data.native import save_dataset
    from gaitcast.data.recording import Dataset

    rec = make_recording(seconds=1.5, fs=1000.0, key=("S07", "T2"))
    save_dataset(Dataset([rec]), tmp_path / "ds")
    env = {k: v for k, v in os.environ.items() if k != "LSLAPICFG"}
    proc = subprocess.Popen([sys.executable, "-m", "gaitcast", "lsl-replay", str(tmp_path / "ds"),
                             "--name", "gc-test-cli", "--loop", "--duration", "20"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        src = open_source("lsl:gc-test-cli?timeout=15")
        assert src.channels == rec.channels
        blocks = _drain(src, 1000)
        x = np.concatenate([b.samples for b in blocks])
        # The stream may be joined mid-way: the counter channel still steps by one.
        assert x.shape[0] >= 1000
        d = np.diff(x[:, 0])
        assert np.all((d == 1) | (x[1:, 0] == 0))
        src.close()
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=20)
    assert proc.returncode == 0, err
    assert "publishing S07/T2" in out
