"""Column names as labs write them: which header column is time, which is the knee angle, which
muscle each EMG column is (docs/data-format.md, "Column names").

Recognised without help (case and separators do not matter):
- time: `time`, `time_s`, `t`, `seconds`, `timestamp`, `time (s)`;
- knee angle: `knee`, `knee_angle`, `knee_deg`, `knee_angle_deg`, `knee_flex*`, `kneeflex*`, with a
  side (`R_knee_flex_deg`, `knee_angle_left`);
- EMG: a muscle code (`MUSCLES`: RF, BF, ...) or its full name (`rectus_femoris`), decorated with
  `EMG`/`sEMG`, a side (`R`, `L`, `right`, `left`) and a unit (`mV`, `uV`, `V`), in any order:
  `EMG_RF`, `R_RF`, `RF_EMG`, `RF (mV)`, `right rectus femoris`.
Anything else needs an explicit mapping, `--columns knee=KneeFlex,BF=HAM,GM=GAS` (target=source;
`skip=NAME` ignores a column), which wins over the aliases.
"""
from __future__ import annotations

import re
from dataclasses import dataclass

from gaitcast.data.recording import MUSCLES
from gaitcast.errors import DataError

_TIME_UNITS = {"s", "sec", "secs", "seconds"}
_SIDES = {"r", "l", "right", "left", "rt", "lt"}
_NOISE = {"emg", "semg", "raw", "mv", "uv", "v", "microvolt", "microvolts", "millivolt", "millivolts"}
_FULL = {re.sub(r"[^a-z]", "", name.lower()): code for code, name in MUSCLES.items()}
# Short forms common in lab exports (e.g. gastrocmed, medial gastrocnemius).
_FULL.update({"gastrocmed": "GM", "gastrocmedial": "GM", "medialgastrocnemius": "GM", "medgastroc": "GM",
              "gastroclat": "GL", "gastroclateral": "GL", "lateralgastrocnemius": "GL", "latgastroc": "GL",
              "tibant": "TA", "tibialisant": "TA", "vastmed": "VM", "vastlat": "VL", "rectfem": "RF",
              "bicfem": "BF", "semiten": "ST", "glutmax": "GMAX", "glutmed": "GMED"})
TARGETS = ("time", "knee", *MUSCLES)


def _tokens(name: str) -> list[str]:
    return [t for t in re.split(r"[^a-z0-9]+", name.lower()) if t]


def classify(name: str) -> str | None:
    """'time', 'knee', a muscle code, or None for a column name nothing recognises."""
    toks = _tokens(name)
    if not toks:
        return None
    if toks[0] in ("time", "t", "timestamp") and set(toks[1:]) <= _TIME_UNITS:
        return "time"
    if toks == ["seconds"]:
        return "time"
    core = [t for t in toks if t not in _SIDES and t not in _NOISE and t not in ("deg", "degrees")]
    joined = "".join(core)
    if core and (core[0] == "knee" or joined.startswith("kneeflex") or joined.startswith("kneeangle")):
        rest = "".join(core[1:]) if core[0] == "knee" else joined
        if rest in ("", "angle", "flex", "flexion", "flexionangle", "angleflex") or \
                joined.startswith(("kneeflex", "kneeangle")):
            return "knee"
    # A sensor's number ("EMG 1") says nothing about the muscle.
    emg_core = [t for t in toks if t not in _SIDES and t not in _NOISE and not t.isdigit()]
    if len(emg_core) == 1 and emg_core[0].upper() in MUSCLES:
        return emg_core[0].upper()
    full = "".join(emg_core)
    return _FULL.get(full)


def parse_mapping(text: str | None) -> dict[str, list[str]]:
    """'knee=KneeFlex,BF=HAM,skip=Marker' -> {'knee': ['KneeFlex'], 'BF': ['HAM'], 'skip': ['Marker']}."""
    out: dict[str, list[str]] = {}
    if not text:
        return out
    for item in str(text).split(","):
        item = item.strip()
        if not item:
            continue
        tgt, sep, src = item.partition("=")
        tgt, src = tgt.strip(), src.strip()
        if not sep or not tgt or not src:
            raise DataError(f"--columns {item!r}: write TARGET=SOURCE, e.g. knee=KneeFlex,BF=HAM (skip=NAME ignores one)")
        key = tgt.lower() if tgt.lower() in ("time", "knee", "skip") else tgt.upper()
        if key not in TARGETS and key != "skip":
            raise DataError(f"--columns {item!r}: {tgt!r} is not time, knee, skip or a muscle code "
                            f"({', '.join(MUSCLES)})")
        out.setdefault(key, []).append(src)
    return out


@dataclass(frozen=True)
class ColumnMap:
    time: int | None
    knee: int
    emg: tuple[int, ...]
    channels: tuple[str, ...]


def resolve(header: list[str], mapping: dict[str, list[str]] | None = None, where: str = "") -> ColumnMap:
    """Map a header to time / knee / muscle columns; errors name the column and what would work."""
    mapping = mapping or {}
    cols = [c.strip() for c in header]
    by_name = {c.lower(): j for j, c in enumerate(cols)}
    role: dict[int, str] = {}
    for tgt, srcs in mapping.items():
        for src in srcs:
            j = by_name.get(src.lower())
            if j is None:
                raise DataError(f"{where}: --columns names {src!r}, which is not in the header {cols}")
            role[j] = tgt
    explicit = set(role.values())
    unknown = []
    for j, c in enumerate(cols):
        if j not in role:
            r = classify(c)
            if r in explicit:          # the mapping chose another column for this (the other side)
                role[j] = "skip"
            elif r is None:
                unknown.append(c)
            else:
                role[j] = r
    if unknown:
        raise DataError(
            f"{where}: column(s) {unknown} not recognised. Map each to time, knee or a muscle code "
            f"({', '.join(MUSCLES)}) with --columns TARGET=NAME, e.g. --columns {'knee' if 'kn' in unknown[0].lower() else 'RF'}"
            f"={unknown[0]}, or ignore it with --columns skip={unknown[0]}")
    knee = [j for j, r in role.items() if r == "knee"]
    if len(knee) != 1:
        found = [cols[j] for j in knee]
        raise DataError(f"{where}: need exactly one knee-angle column, found {found or 'none'} in {cols}; "
                        "name it with --columns knee=NAME")
    times = [j for j, r in role.items() if r == "time"]
    if len(times) > 1:
        raise DataError(f"{where}: several time columns {[cols[j] for j in times]}; keep one with "
                        f"--columns skip={cols[times[1]]}")
    emg = sorted(j for j, r in role.items() if r in MUSCLES)
    names = [role[j] for j in emg]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        both = [cols[j] for j in emg if role[j] in dup]
        raise DataError(f"{where}: columns {both} all map to {', '.join(dup)} (both sides?); choose one with "
                        f"--columns {dup[0]}={both[0]},skip={both[1]}")
    if not emg:
        raise DataError(f"{where}: no EMG column in {cols}; name muscles with --columns RF=NAME,...")
    return ColumnMap(times[0] if times else None, knee[0], tuple(emg), tuple(names))


def name_from(pattern: str | None, stem: str, what: str) -> str | None:
    """The subject or trial from a file name with a regular expression (its first group, or the
    whole match): e.g. --subject-from 'S(\\d+)' on 'S07_walk2' gives '07'."""
    if not pattern:
        return None
    try:
        m = re.search(pattern, stem)
    except re.error as exc:
        raise DataError(f"--{what}-from {pattern!r} is not a regular expression: {exc}") from None
    if m is None:
        raise DataError(f"--{what}-from {pattern!r} does not match the file name {stem!r}")
    return m.group(1) if m.groups() else m.group(0)
