"""Helpers of the LSL tests (Python host and gaitcast-rt): an sEMG outlet as an amplifier driver
publishes it, and which sockets a process has bound, from /proc, to check that nothing listens
beyond loopback (the Python inlet in this process, gaitcast-rt in a child)."""
from __future__ import annotations

import os


def emg_outlet(pylsl, name, source_id, channels=("RF", "VL", "BF"), fs=500.0):
    """A float32 sEMG outlet with labelled channels in volts; `pylsl` as imported with the
    loopback-only configuration (gaitcast.online.lsl_env.import_pylsl)."""
    info = pylsl.StreamInfo(name, "EMG", len(channels), fs, pylsl.cf_float32, source_id)
    chans = info.desc().append_child("channels")
    for c in channels:
        ch = chans.append_child("channel")
        ch.append_child_value("label", c)
        ch.append_child_value("unit", "V")
    return pylsl.StreamOutlet(info, chunk_size=0, max_buffered=30)


def bound_sockets(pid="self") -> list[tuple[str, str, int]]:
    """(protocol, local address, port) of the process's bound sockets; IPv6 addresses as "v6:HEX"."""
    inodes = set()
    for fd in os.listdir(f"/proc/{pid}/fd"):
        try:
            link = os.readlink(f"/proc/{pid}/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out = []
    for proto in ("tcp", "udp", "tcp6", "udp6"):
        try:
            lines = open(f"/proc/{pid}/net/{proto}").read().splitlines()[1:]
        except OSError:
            continue
        for ln in lines:
            f = ln.split()
            if f[9] not in inodes:
                continue
            hexaddr, hexport = f[1].split(":")
            if proto.endswith("6"):
                addr = "v6:" + hexaddr
            else:
                addr = ".".join(str(int(hexaddr[i:i + 2], 16)) for i in (6, 4, 2, 0))
            out.append((proto, addr, int(hexport, 16)))
    return out
