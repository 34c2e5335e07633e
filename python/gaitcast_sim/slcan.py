"""The simulator as an SLCAN (LAWICEL ASCII) USB-CAN adapter on a pseudo-terminal.

Answers the adapter commands a host sends (python-can's slcan interface among them):
S0..S8 bitrate, s custom timing, O open, L listen-only, C close, V version, v firmware, N serial
number, F status flags, Z timestamps, and frames t/T/r/R. OK is CR, error is BEL; a frame sent
while the channel is open is acknowledged with z CR (standard) or Z CR (extended).
"""
from __future__ import annotations

from collections.abc import Callable

from gaitcast_sim.pty_link import PtyLink

OK, ERR = b"\r", b"\a"
BITRATES = {"S0": 10_000, "S1": 20_000, "S2": 50_000, "S3": 100_000, "S4": 125_000,
            "S5": 250_000, "S6": 500_000, "S7": 800_000, "S8": 1_000_000}
VERSION = b"V1013\r"
SERIAL = b"NGC01\r"


def encode_frame(arb_id: int, extended: bool, data: bytes) -> bytes:
    head = f"T{arb_id:08X}" if extended else f"t{arb_id:03X}"
    return (head + str(len(data)) + data.hex().upper()).encode() + OK


# Status flags (F): bit 2 error warning, bit 5 error passive, bit 7 bus error. Bus-off, which
# LAWICEL has no flag for, is reported as all three, as slcan adapter firmwares do.
FLAGS_PASSIVE = 0x24
FLAGS_BUS_OFF = 0xA4


class SlcanAdapter:
    """Parses the host's SLCAN lines; calls on_frame(arb_id, extended, data, t_us) for frames.

    Bus faults (`bus_fault(t_us)` returns "passive", "bus_off" or None for the physical bus): in
    error-passive frames pass and F reports it; a bus-off latches: frames are refused (BEL) and
    nothing is received until the host closes (C) and re-opens (O) the channel after the fault has
    ended, as slcan adapters never leave bus-off by themselves."""

    def __init__(self, pty: PtyLink, on_frame: Callable[[int, bool, bytes, int], None],
                 bus_fault: Callable[[], str | None] | None = None) -> None:
        self.pty = pty
        self.on_frame = on_frame
        self.bus_fault = bus_fault or (lambda: None)
        self.bus_off = False
        self.bus_off_entries = 0
        self.refused_frames = 0
        self.is_open = False
        self.bitrate = 1_000_000
        self._buf = bytearray()
        self.errors = 0

    def feed(self, data: bytes, t_us: int) -> None:
        self._buf += data
        while True:
            i = self._buf.find(b"\r")
            if i < 0:
                if len(self._buf) > 64:  # no command is this long: garbage
                    self._buf.clear()
                    self.errors += 1
                return
            line = self._buf[:i].decode("ascii", "replace").lstrip("\n")
            del self._buf[:i + 1]
            self.pty.write(self._handle(line, t_us))

    def _check_bus(self) -> str | None:
        fault = self.bus_fault()
        if fault == "bus_off" and self.is_open and not self.bus_off:
            self.bus_off = True
            self.bus_off_entries += 1
        return fault

    def _handle(self, line: str, t_us: int) -> bytes:
        if not line:
            return OK
        fault = self._check_bus()
        c = line[0]
        if line in BITRATES:
            if self.is_open:
                return ERR
            self.bitrate = BITRATES[line]
            return OK
        if c in "sY" or c == "Z":
            return ERR if self.is_open and c != "Z" else OK
        if c in "OL":
            self.is_open = True
            self.bus_off = fault == "bus_off"   # re-opening while the fault lasts: bus-off again
            self.bus_off_entries += int(self.bus_off)
            return OK
        if c == "C":
            self.is_open = False
            return OK
        if c == "V":
            return VERSION
        if c == "v":
            return b"vGC01\r"
        if c == "N":
            return SERIAL
        if c == "F":
            flags = FLAGS_BUS_OFF if self.bus_off else (FLAGS_PASSIVE if fault == "passive" else 0)
            return f"F{flags:02X}\r".encode()
        if c in "tTrR":
            if not self.is_open:
                return ERR
            ext = c in "TR"
            try:
                n_id = 8 if ext else 3
                arb = int(line[1:1 + n_id], 16)
                dlc = int(line[1 + n_id])
                data = bytes.fromhex(line[2 + n_id:2 + n_id + 2 * dlc]) if c in "tT" else b""
                if dlc > 8 or (c in "tT" and len(data) != dlc):
                    raise ValueError
            except (ValueError, IndexError):
                self.errors += 1
                return ERR
            if self.bus_off:
                self.refused_frames += 1
                return ERR
            if c in "tT":
                self.on_frame(arb, ext, data, t_us)
            return b"Z\r" if ext else b"z\r"
        self.errors += 1
        return ERR

    def send(self, arb_id: int, extended: bool, data: bytes) -> None:
        self._check_bus()
        if self.is_open and not self.bus_off:
            self.pty.write(encode_frame(arb_id, extended, data))
