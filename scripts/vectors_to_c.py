#!/usr/bin/env python3
"""Writes the shared test vectors (tests/vectors/uart.json, mit.json) as a C99 header, for the
firmware core's tests on a microcontroller, which has no file system and no JSON parser.

    python3 scripts/vectors_to_c.py tests/vectors OUT.h

The header holds the same cases the host's GoogleTest suites read from the JSON files (CRC, frame
building, parser streams, the scripted UART session, MIT scaling, commands, replies, special
frames). Doubles are written as C99 hex-float literals, so the MCU build sees exactly the
host's values. Any change to the JSON files regenerates the header at build time.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path


def unhex(s: str) -> list[int]:
    return [int(t, 16) for t in s.split()]


def c_str(s: str) -> str:
    return json.dumps(s)  # a JSON string of ASCII text is a valid C string literal


def c_double(x: float) -> str:
    return float(x).hex()


class Out:
    def __init__(self) -> None:
        self.lines: list[str] = []
        self.n = 0

    def bytes_(self, data: list[int]) -> str:
        """A named byte array (C has no empty array: a one-byte pad for empty data), its name."""
        self.n += 1
        name = f"gcv_b{self.n}"
        body = ", ".join(f"0x{b:02X}" for b in data) or "0x00"
        self.lines.append(f"static const uint8_t {name}[] = {{{body}}};")
        return name


def main(vectors_dir: str, out_path: str) -> int:
    vdir = Path(vectors_dir)
    try:
        uart = json.loads((vdir / "uart.json").read_text())
        mit = json.loads((vdir / "mit.json").read_text())
    except (OSError, ValueError) as e:
        print(f"vectors_to_c: cannot read the vectors in {vdir}: {e}", file=sys.stderr)
        return 1
    known = {"uart.json": (uart, {"crc", "frames", "streams", "session"}),
             "mit.json": (mit, {"motor", "range", "scaling", "commands", "replies", "special"})}
    for fname, (doc, keys) in known.items():
        extra = set(doc) - keys
        if extra:
            print(f"vectors_to_c: {fname} has sections this script does not convert: {sorted(extra)}; "
                  f"add them to scripts/vectors_to_c.py and firmware/mcu/test_vectors.c so that the MCU "
                  f"build runs every vector the host runs", file=sys.stderr)
            return 1
    o = Out()
    rows: dict[str, list[str]] = {}

    def blob(hexstr: str) -> str:
        d = unhex(hexstr)
        return f"{o.bytes_(d)}, {len(d)}u"

    rows["crc"] = [f"{{{blob(v['data'])}, {int(v['crc'])}u}}" for v in uart["crc"]]
    rows["frames"] = [f"{{{c_str(v['name'])}, {int(v['cmd'])}u, {blob(v['payload'])}, {blob(v['frame'])}}}"
                      for v in uart["frames"]]
    stream_rows = []
    for i, v in enumerate(uart["streams"]):
        frames = [f"{{{int(cmd)}u, {blob(payload)}}}" for cmd, payload in v["frames"]]
        fname = f"gcv_stream_frames_{i}"
        o.lines.append(f"static const gcv_frame_t {fname}[] = {{{', '.join(frames) or '{0u, gcv_b0, 0u}'}}};")
        stream_rows.append(f"{{{c_str(v['name'])}, {blob(v['stream'])}, {fname}, {len(v['frames'])}u, "
                           f"{int(v['crc_errors'])}u, {int(v['frame_errors'])}u}}")
    rows["streams"] = stream_rows
    rows["session"] = [f"{{{c_str(v['name'])}, {blob(v['rx'])}, {int(v['now_us'])}u, {blob(v['tx'])}}}"
                       for v in uart["session"]]

    r = mit["range"]
    range_c = ", ".join(c_double(r[k]) for k in ("p_min", "p_max", "v_min", "v_max", "t_min", "t_max",
                                                 "kp_min", "kp_max", "kd_min", "kd_max", "pole_pairs",
                                                 "gear_ratio", "kt_nm_per_a"))
    scal = []
    for s in mit["scaling"]:
        if "x" in s:
            scal.append(f"{{{c_double(s['min'])}, {c_double(s['max'])}, {int(s['bits'])}u, 1, "
                        f"{c_double(s['x'])}, {int(s['u'])}u, 0.0}}")
        else:
            scal.append(f"{{{c_double(s['min'])}, {c_double(s['max'])}, {int(s['bits'])}u, 0, 0.0, "
                        f"{int(s['u'])}u, {c_double(s['decoded'])}}}")
    rows["scaling"] = scal

    def profile(v: dict) -> str:
        if v["profile"] not in ("legacy", "cubemars_v3"):
            raise ValueError(f"unknown MIT profile {v['profile']!r} in mit.json")
        return "GC_MIT_CUBEMARS_V3" if v["profile"] == "cubemars_v3" else "GC_MIT_LEGACY"

    rows["commands"] = [
        f"{{{profile(c)}, {{{', '.join(c_double(c[k]) for k in ('p', 'v', 'kp', 'kd', 't'))}}}, "
        f"{blob(c['data'])}, {{{', '.join(c_double(x) for x in c['decoded'])}}}}}" for c in mit["commands"]]
    rows["replies"] = [
        f"{{{profile(c)}, {int(c['motor_id'])}u, {{{', '.join(c_double(c[k]) for k in ('p', 'v', 't', 'temperature_c'))}, "
        f"{int(c['error'])}u}}, {1 if c['long'] else 0}, {blob(c['data'])}, "
        f"{{{', '.join(c_double(x) for x in c['decoded'])}}}}}" for c in mit["replies"]]
    kinds = {"enter": "GC_MIT_ENTER", "exit": "GC_MIT_EXIT", "zero": "GC_MIT_ZERO"}
    rows["special"] = [f"{{{blob(s['data'])}, {kinds[s['kind']]}}}" for s in mit["special"]]

    types = {
        "crc": "gcv_crc_t", "frames": "gcv_build_t", "streams": "gcv_stream_t", "session": "gcv_step_t",
        "scaling": "gcv_scaling_t", "commands": "gcv_command_t", "replies": "gcv_reply_t",
        "special": "gcv_special_t",
    }
    text = [
        "/* Generated by scripts/vectors_to_c.py from the tests/vectors JSON files: do not edit. */",
        "#ifndef GC_VECTORS_GENERATED_H", "#define GC_VECTORS_GENERATED_H",
        "#include <stddef.h>", "#include <stdint.h>", '#include "gc_mit.h"', "",
        "typedef struct { const uint8_t *data; size_t len; } gcv_bytes_t;",
        "typedef struct { const uint8_t *data; size_t len; uint16_t crc; } gcv_crc_t;",
        "typedef struct { const char *name; uint8_t cmd; const uint8_t *payload; size_t payload_len;",
        "                 const uint8_t *frame; size_t frame_len; } gcv_build_t;",
        "typedef struct { uint8_t cmd; const uint8_t *payload; size_t payload_len; } gcv_frame_t;",
        "typedef struct { const char *name; const uint8_t *stream; size_t len; const gcv_frame_t *frames;",
        "                 size_t n_frames; uint32_t crc_errors; uint32_t frame_errors; } gcv_stream_t;",
        "typedef struct { const char *name; const uint8_t *rx; size_t rx_len; uint32_t now_us;",
        "                 const uint8_t *tx; size_t tx_len; } gcv_step_t;",
        "typedef struct { double min, max; unsigned bits; int has_x; double x; uint32_t u; double decoded; } gcv_scaling_t;",
        "typedef struct { int profile; gc_mit_cmd_t cmd; const uint8_t *data; size_t len; double decoded[5]; } gcv_command_t;",
        "typedef struct { int profile; uint8_t motor_id; gc_mit_reply_t state; int long_reply; const uint8_t *data;",
        "                 size_t len; double decoded[3]; } gcv_reply_t;",
        "typedef struct { const uint8_t *data; size_t len; int kind; } gcv_special_t;", "",
        "static const uint8_t gcv_b0[] = {0x00};",
        *o.lines, "",
        f"static const gc_mit_range_t gcv_range = {{{range_c}}};",
    ]
    for key, vals in rows.items():
        text.append(f"static const {types[key]} gcv_{key}[] = {{\n  " + ",\n  ".join(vals) + "\n};")
        text.append(f"#define GCV_N_{key.upper()} {len(vals)}u")
    text += ["", "#endif", ""]
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text("\n".join(text))
    tmp.replace(out)
    return 0


if __name__ == "__main__":
    if len(sys.argv) != 3:
        print("usage: vectors_to_c.py VECTORS_DIR OUT.h", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(sys.argv[1], sys.argv[2]))
