"""Writes the shared test vectors (uart.json, mit.json) checked by the C tests
(firmware/tests) and the Python tests (tests/link). Rerun after a protocol change:

    .venv/bin/python tests/vectors/make_vectors.py

Anchors that do not come from gaitcast's own code are marked "source" in the JSON: the CRC-16/XMODEM
check value and the CubeMars manual's example frame. Expected device replies are built from the
protocol text (docs/protocol.md), frame by frame, not by running the firmware.
"""
from __future__ import annotations

import json
import struct
from pathlib import Path

from gaitcast.link import mit
from gaitcast.link import protocol as P

HERE = Path(__file__).resolve().parent


def hx(b: bytes) -> str:
    return b.hex(" ").upper()


def uart() -> dict:
    crc = [
        {"data": hx(b"123456789"), "crc": 0x31C3, "source": "CRC-16/XMODEM check value"},
        {"data": "45", "crc": 0x1861, "source": "CubeMars AK manual example AA 01 45 18 61 BB"},
        {"data": "", "crc": 0},
        {"data": "00", "crc": 0},
        {"data": "FF FF", "crc": P.crc16_xmodem(b"\xff\xff")},
    ]
    frames = [
        {"name": "manual example", "cmd": 0x45, "payload": "", "frame": "AA 01 45 18 61 BB",
         "source": "CubeMars AK manual"},
        {"name": "PING", "cmd": P.PING, "payload": hx(struct.pack(">I", 0x12345678))},
        {"name": "ENABLE", "cmd": P.ENABLE, "payload": ""},
        {"name": "SET_TARGET", "cmd": P.SET_TARGET,
         "payload": hx(P.pack_target(7, 123456789, 45.5, -120.25, 0))},
        {"name": "SET_CONFIG", "cmd": P.SET_CONFIG, "payload": hx(P.Config(150, 0, 120, 500).pack())},
        {"name": "max payload", "cmd": 0x7F, "payload": hx(bytes(range(63)))},
    ]
    for f in frames:
        built = hx(P.build_frame(f["cmd"], bytes.fromhex(f["payload"])))
        assert f.setdefault("frame", built) == built, f
    good = P.build_frame(P.GET_STATUS)
    ping = P.build_frame(P.PING, b"\x01\x02\x03\x04")
    bad_crc = bytearray(ping)
    bad_crc[-2] ^= 0x01
    bad_tail = bytearray(ping)
    bad_tail[-1] = 0xBC
    streams = [
        {"name": "garbage then frame", "stream": hx(b"\x00\x13\xff" + good),
         "frames": [[P.GET_STATUS, ""]], "crc_errors": 0, "frame_errors": 0},
        {"name": "bad LEN 0 then frame", "stream": hx(b"\xaa\x00" + good),
         "frames": [[P.GET_STATUS, ""]], "crc_errors": 0, "frame_errors": 1},
        {"name": "bad LEN 65 then frame", "stream": hx(b"\xaa\x41" + good),
         "frames": [[P.GET_STATUS, ""]], "crc_errors": 0, "frame_errors": 1},
        {"name": "bad CRC then frame", "stream": hx(bytes(bad_crc) + good),
         "frames": [[P.GET_STATUS, ""]], "crc_errors": 1, "frame_errors": 0},
        {"name": "bad tail then frame", "stream": hx(bytes(bad_tail) + good),
         "frames": [[P.GET_STATUS, ""]], "crc_errors": 0, "frame_errors": 1},
        {"name": "stray head before frame", "stream": hx(b"\xaa" + ping),
         "frames": [[P.PING, "01 02 03 04"]], "crc_errors": 0, "frame_errors": 1},
        {"name": "truncated frame then frame", "stream": hx(ping[:5] + good),
         "frames": [[P.GET_STATUS, ""]], "crc_errors": 0, "frame_errors": 1},
        {"name": "two frames back to back", "stream": hx(ping + good),
         "frames": [[P.PING, "01 02 03 04"], [P.GET_STATUS, ""]], "crc_errors": 0,
         "frame_errors": 0},
    ]

    # A scripted exchange with a fresh device (no controller ticks: measured angle 0).
    def status(state, faults, ok, crc_e, frame_e, t):
        return P.build_frame(P.STATUS, struct.pack(">BBHHHI", state, faults, ok, crc_e, frame_e, t))

    def nack(cmd, reason):
        return P.build_frame(P.NACK, bytes([cmd, reason]))

    def target(seq, angle, vel=0.0, t_emg=1000):
        return P.build_frame(P.SET_TARGET, P.pack_target(seq, t_emg, angle, vel, 0))

    def telem(seq, t_emg, t_rx, faults, state=1):
        return P.build_frame(P.TELEMETRY, struct.pack(">HIIhhhBB", seq, t_emg, t_rx, 0, 0, 0, state,
                                                      faults))

    cfg = P.Config(150, -5, 120, 600)  # the defaults: gaitcast.limits.DEFAULT_LIMITS
    steps = [
        ("status in IDLE", P.build_frame(P.GET_STATUS), 1000, status(0, 0, 1, 0, 0, 1000)),
        ("target in IDLE", target(1, 10), 2000, nack(P.SET_TARGET, 3)),
        ("ping", P.build_frame(P.PING, b"\xde\xad\xbe\xef"), 3000,
         P.build_frame(P.PONG, b"\xde\xad\xbe\xef" + struct.pack(">I", 3000))),
        ("get config", P.build_frame(P.GET_CONFIG), 4000, P.build_frame(P.CONFIG, cfg.pack())),
        ("invalid config min>max", P.build_frame(P.SET_CONFIG, P.Config(150, 90, 10, 500).pack()),
         5000, nack(P.SET_CONFIG, 4)),
        ("set config", P.build_frame(P.SET_CONFIG, P.Config(200, 0, 110, 300).pack()), 6000,
         P.build_frame(P.CONFIG, P.Config(200, 0, 110, 300).pack())),
        ("unknown command", P.build_frame(0x33), 7000, nack(0x33, 1)),
        ("bad length", P.build_frame(P.ENABLE, b"\x00"), 8000, nack(P.ENABLE, 2)),
        ("enable", P.build_frame(P.ENABLE), 9000, status(1, 0, 9, 0, 0, 9000)),
        ("set config when ACTIVE", P.build_frame(P.SET_CONFIG, cfg.pack()), 10000,
         nack(P.SET_CONFIG, 3)),
        # 0 deg from the measured 0 deg: no clamp
        ("first target any seq", target(40000, 0.0, 0.0, 111), 20000, telem(40000, 111, 20000, 0)),
        ("stale seq (same)", target(40000, 1.0), 21000, nack(P.SET_TARGET, 5)),
        ("stale seq (older)", target(39000, 1.0), 22000, nack(P.SET_TARGET, 5)),
        # 4 deg in 50 ms at 300 deg/s allows 15 deg: no clamp
        ("newer seq", target(40001, 4.0, 0.0, 222), 70000, telem(40001, 222, 70000, 0)),
        ("joint clamp", target(40002, 130.0, 0.0, 333), 120000, telem(40002, 333, 120000, 0x06)),
        ("velocity clamp", target(40003, 110.0, 320.0, 444), 170000, telem(40003, 444, 170000, 0x04)),
        ("in range again", target(40004, 109.0, 0.0, 555), 220000, telem(40004, 555, 220000, 0)),
        ("bad CRC counted", bytes(bad_crc), 230000, b""),
        ("status shows link fault", P.build_frame(P.GET_STATUS), 240000,
         status(1, 0x08, 18, 1, 0, 240000)),
        ("disable", P.build_frame(P.DISABLE), 250000, status(0, 0x08, 19, 1, 0, 250000)),
        ("clear faults", P.build_frame(P.CLEAR_FAULTS), 260000, status(0, 0, 20, 1, 0, 260000)),
    ]
    session = [{"name": n, "rx": hx(rx), "now_us": t, "tx": hx(tx)} for n, rx, t, tx in steps]
    return {"crc": crc, "frames": frames, "streams": streams, "session": session}


def mit_vectors() -> dict:
    r = mit.MOTORS["AK80-9"]
    rng = {k: getattr(r, k) for k in ("p_min", "p_max", "v_min", "v_max", "t_min", "t_max",
                                      "kp_min", "kp_max", "kd_min", "kd_max", "pole_pairs",
                                      "gear_ratio", "kt_nm_per_a")}
    scaling = []
    for lo, hi, bits in ((r.p_min, r.p_max, 16), (r.v_min, r.v_max, 12), (r.t_min, r.t_max, 12),
                         (r.kp_min, r.kp_max, 12), (r.kd_min, r.kd_max, 12)):
        top = (1 << bits) - 1
        for x, u in ((lo, 0), (hi, top), (lo - 1.0, 0), (hi + 1.0, top), ((lo + hi) / 2, None)):
            got = mit.float_to_uint(x, lo, hi, bits)
            if u is not None:
                assert got == u, (lo, hi, bits, x, got)
            scaling.append({"min": lo, "max": hi, "bits": bits, "x": x, "u": got})
        for u in (0, top, top // 2):
            scaling.append({"min": lo, "max": hi, "bits": bits, "u": u,
                            "decoded": mit.uint_to_float(u, lo, hi, bits)})
    commands, replies = [], []
    cases = [(0.0, 0.0, 0.0, 0.0, 0.0), (r.p_min, r.v_min, r.kp_min, r.kd_min, r.t_min),
             (r.p_max, r.v_max, r.kp_max, r.kd_max, r.t_max), (1.0, -2.5, 50.0, 1.2, 3.3),
             (99.0, -99.0, 1e6, -1.0, 1e3)]
    for profile in mit.PROFILES:
        for p, v, kp, kd, t in cases:
            d = mit.pack_command(profile, r, p, v, kp, kd, t)
            commands.append({"profile": profile, "p": p, "v": v, "kp": kp, "kd": kd, "t": t,
                             "data": hx(d), "decoded": list(mit.unpack_command(profile, r, d))})
        for p, v, t, temp, err, long in ((0.0, 0.0, 0.0, 25.0, 0, True),
                                         (r.p_max, r.v_max, r.t_max, 80.0, 1, True),
                                         (r.p_min, r.v_min, r.t_min, -20.0, 0, False),
                                         (1.5, -3.0, 4.0, 40.0, 0, True)):
            if profile == "cubemars_v3" and not long:
                continue
            d = mit.pack_reply(profile, r, 1, p, v, t, temp, err, long)
            rep = mit.unpack_reply(profile, r, d)
            replies.append({"profile": profile, "motor_id": 1, "p": p, "v": v, "t": t,
                            "temperature_c": temp, "error": err, "long": long, "data": hx(d),
                            "decoded": [rep.p, rep.v, rep.t]})
    special = [{"data": hx(mit.ENTER), "kind": "enter"}, {"data": hx(mit.EXIT), "kind": "exit"},
               {"data": hx(mit.ZERO), "kind": "zero"}]
    return {"motor": "AK80-9", "range": rng, "scaling": scaling, "commands": commands,
            "replies": replies, "special": special}


def main() -> None:
    for name, data in (("uart.json", uart()), ("mit.json", mit_vectors())):
        (HERE / name).write_text(json.dumps(data, indent=1) + "\n")
        print(f"wrote {HERE / name}")


if __name__ == "__main__":
    main()
