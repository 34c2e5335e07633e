"""CAN bus health seen from python-can: error frames, error-passive, bus-off, a vanished adapter.

Sources, by interface (docs/protocol.md, "Bus state and recovery"):
- socketcan (and virtual, where the simulator sends them): error frames, whose class bits
  (linux/can/error.h) say controller warning/passive (CAN_ERR_CRTL, data[1]), bus-off
  (CAN_ERR_BUSOFF) and restarted (CAN_ERR_RESTARTED);
- slcan: the adapter's status flags (LAWICEL `F` command: bit 2 error warning, bit 5 error
  passive, bit 7 bus error); python-can drops every non-frame line, so `read_slcan_flags` asks
  for them itself. LAWICEL has no bus-off flag: bus error together with error passive is read as
  bus-off. slcan adapters never leave bus-off by themselves, only a close (`C`) and open (`O`);
- any interface: a send or receive that raises because the port vanished (adapter gone).

Each event is counted in the link's stats (`bus_error_frames`, `bus_error_warning`,
`bus_error_passive`, `bus_off`, `bus_adapter_gone`, `bus_reopened`, `bus_reopen_failed`), so the
session logs and summarises them like every other link error.
"""
from __future__ import annotations

import time

# linux/can/error.h
CAN_ERR_CRTL = 0x00000004
CAN_ERR_BUSOFF = 0x00000040
CAN_ERR_RESTARTED = 0x00000100
CAN_ERR_CRTL_RX_WARNING, CAN_ERR_CRTL_TX_WARNING = 0x04, 0x08
CAN_ERR_CRTL_RX_PASSIVE, CAN_ERR_CRTL_TX_PASSIVE = 0x10, 0x20

# LAWICEL status flags (the `F` command's two hex digits)
SLCAN_ERROR_WARNING, SLCAN_ERROR_PASSIVE, SLCAN_BUS_ERROR = 1 << 2, 1 << 5, 1 << 7

ACTIVE, WARNING, PASSIVE, BUS_OFF, GONE = "active", "warning", "passive", "bus_off", "gone"
_COUNTER = {WARNING: "bus_error_warning", PASSIVE: "bus_error_passive", BUS_OFF: "bus_off",
            GONE: "bus_adapter_gone"}


class BusHealth:
    """The bus state of one CAN link and its history (for the session log and summary)."""

    def __init__(self, stats) -> None:
        self.stats = stats
        self.state = ACTIVE
        self.history: list[tuple[float, str, str]] = []   # (monotonic s, new state, why)
        self.reopens = 0

    @property
    def needs_reopen(self) -> bool:
        return self.state in (BUS_OFF, GONE)

    def set(self, state: str, why: str) -> None:
        if state == self.state:
            return
        self.state = state
        self.history.append((time.monotonic(), state, why))
        del self.history[:-200]
        if state in _COUNTER:
            self.stats.error(_COUNTER[state])

    def on_error_frame(self, arbitration_id: int, data: bytes) -> None:
        self.stats.error("bus_error_frames")
        cls = arbitration_id & 0x1FFFFFFF
        if cls & CAN_ERR_BUSOFF:
            self.set(BUS_OFF, "error frame: bus-off")
        elif cls & CAN_ERR_RESTARTED:
            self.set(ACTIVE, "error frame: controller restarted")
        elif cls & CAN_ERR_CRTL and len(data) > 1:
            ctrl = data[1]
            if ctrl & (CAN_ERR_CRTL_RX_PASSIVE | CAN_ERR_CRTL_TX_PASSIVE):
                self.set(PASSIVE, "error frame: controller error-passive")
            elif ctrl & (CAN_ERR_CRTL_RX_WARNING | CAN_ERR_CRTL_TX_WARNING):
                self.set(WARNING, "error frame: controller error warning")

    def on_slcan_flags(self, flags: int) -> None:
        # LAWICEL has no bus-off flag: adapters report it as bus error with error passive.
        if flags & SLCAN_BUS_ERROR and flags & SLCAN_ERROR_PASSIVE:
            self.set(BUS_OFF, f"slcan flags 0x{flags:02X}: bus error + error passive (bus-off)")
        elif flags & SLCAN_ERROR_PASSIVE:
            self.set(PASSIVE, f"slcan flags 0x{flags:02X}: error passive")
        elif flags & (SLCAN_ERROR_WARNING | SLCAN_BUS_ERROR):
            self.set(WARNING, f"slcan flags 0x{flags:02X}: error warning")
        elif self.state in (WARNING, PASSIVE):
            self.set(ACTIVE, "slcan flags clear")

    def gone(self, why: str) -> None:
        self.set(GONE, why)

    def as_dict(self) -> dict:
        return {"state": self.state, "reopens": self.reopens,
                "transitions": [{"state": s, "why": w} for _, s, w in self.history[-20:]]}


def read_slcan_flags(bus, timeout_s: float = 0.1) -> int | None:
    """The adapter's status flags (None when it does not answer); the frames read meanwhile are
    queued back for python-can."""
    bus._write("F")
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        s = bus._read(max(0.0, deadline - time.monotonic()))
        if not s:
            continue
        if s[0] == "F" and len(s) >= 3:
            try:
                return int(s[1:3], 16)
            except ValueError:
                return None
        if s[0] in "tTrRdDbBx":
            bus._queue.put_nowait(s)
    return None
