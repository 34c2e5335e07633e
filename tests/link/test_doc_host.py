"""A host written from docs/protocol.md alone (no gaitcast.link code) drives the simulator, and
every example frame in the document is a valid frame."""
import os
import re
import select
import struct
import time
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "protocol.md"


def crc(data: bytes) -> int:  # the document's snippet
    c = 0
    for b in data:
        c ^= b << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
    return c


def frame(cmd: int, payload: bytes = b"") -> bytes:
    body = bytes([cmd]) + payload
    c = crc(body)
    return bytes([0xAA, len(body)]) + body + bytes([c >> 8, c & 0xFF, 0xBB])


def read_frame(fd: int, timeout_s: float = 1.0) -> tuple[int, bytes]:
    buf = b""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if select.select([fd], [], [], 0.05)[0]:
            buf += os.read(fd, 256)
        if len(buf) >= 2 and buf[0] == 0xAA and len(buf) >= buf[1] + 5:
            n = buf[1]
            body = buf[2:2 + n]
            assert buf[n + 4] == 0xBB and (buf[2 + n] << 8 | buf[3 + n]) == crc(body)
            return body[0], body[1:]
    raise AssertionError("no frame")


def test_example_frames_in_the_document_are_valid():
    text = DOC.read_text()
    frames = re.findall(r"`(AA(?: [0-9A-F]{2})+)`", text)
    assert len(frames) >= 14
    for f in frames:
        b = bytes.fromhex(f)
        assert b[1] + 5 == len(b) and b[-1] == 0xBB, f
        assert crc(b[2:-3]) == b[-3] << 8 | b[-2], f


def test_host_from_the_document_drives_the_simulator(tmp_path):
    import termios
    import tty

    from gaitcast_sim import Simulator

    path = str(tmp_path / "exo")
    with Simulator("uart", pty_link=path, start_angle_deg=20.0):
        fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        try:
            tty.setraw(fd)
            termios.tcflush(fd, termios.TCIOFLUSH)
            # SET_CONFIG in IDLE: a 1 s watchdog, so a loaded test machine cannot trip it
            os.write(fd, frame(0x21, struct.pack(">HhhH", 1000, 0, 12000, 50000)))
            assert read_frame(fd) == (0xA1, struct.pack(">HhhH", 1000, 0, 12000, 50000))
            os.write(fd, frame(0x02))  # ENABLE
            cmd, p = read_frame(fd)
            assert cmd == 0x82 and p[0] == 1  # STATUS, ACTIVE
            for seq in range(1, 11):
                t = time.monotonic_ns() // 1000 & 0xFFFFFFFF
                os.write(fd, frame(0x10, struct.pack(">HIhhB", seq, t, 2500, 0, 0)))
                cmd, p = read_frame(fd)
                assert cmd == 0x90
                rseq, t_emg, t_rx, angle, vel, torque, state, faults = struct.unpack(">HIIhhhBB", p)
                assert (rseq, t_emg, state) == (seq, t, 1)
                assert 0 <= (t_rx - t) & 0xFFFFFFFF < 100_000  # same clock, receive after send
                time.sleep(0.02)
            assert abs(angle / 100 - 25.0) < 5.0
            os.write(fd, frame(0x10, struct.pack(">HIhhB", 3, 0, 2500, 0, 0)))  # stale seq
            assert read_frame(fd) == (0xEE, bytes([0x10, 5]))
        finally:
            os.close(fd)
