"""Sample sources for `gaitcast run` and `gaitcast calibrate`, opened from a spec string:

    replay:PATH[?recording=SUBJECT/TRIAL&speed=F&start=S&stall=AT:DUR&nan=AT:DUR]
    lsl:NAME[?timeout=S]

`speed` is the replay rate (1 = real time, the default; `max` = as fast as possible).
"""
from __future__ import annotations

from urllib.parse import parse_qsl

from gaitcast.online.errors import SourceError
from gaitcast.online.sources.base import SampleBlock, Source, check_against_bundle
from gaitcast.online.sources.replay import ReplayFaults, ReplaySource, load_recording

__all__ = ["SampleBlock", "Source", "ReplaySource", "ReplayFaults", "open_source",
           "check_against_bundle", "load_recording", "parse_source_spec"]

_REPLAY_KEYS = {"recording", "speed", "start", "duration", "stall", "nan", "block_ms"}
_LSL_KEYS = {"timeout"}


def parse_source_spec(spec: str) -> tuple[str, str, dict]:
    """('replay'|'lsl', target, options) from a spec string; errors say the accepted forms."""
    kind, sep, rest = str(spec).partition(":")
    if not sep or kind not in ("replay", "lsl") or not rest:
        raise SourceError(f"source {spec!r}: expected replay:PATH[?speed=F&recording=S/T] or lsl:NAME")
    target, _, query = rest.partition("?")
    opts = dict(parse_qsl(query, keep_blank_values=True, strict_parsing=False)) if query else {}
    allowed = _REPLAY_KEYS if kind == "replay" else _LSL_KEYS
    bad = sorted(set(opts) - allowed)
    if bad:
        raise SourceError(f"source {spec!r}: unknown option(s) {bad}; {kind} takes {sorted(allowed)}")
    return kind, target, opts


def _float(spec, key, v) -> float:
    try:
        return float("inf") if v in ("max", "inf") else float(v)
    except ValueError:
        raise SourceError(f"source {spec!r}: {key}={v!r} is not a number") from None


def _span(spec, key, v) -> tuple[float, float]:
    at, sep, dur = v.partition(":")
    if not sep:
        raise SourceError(f"source {spec!r}: {key}={v!r}; write {key}=AT:DURATION in seconds")
    return _float(spec, key, at), _float(spec, key, dur)


def open_source(spec: str, lsl_config=None) -> Source:
    kind, target, o = parse_source_spec(spec)
    if kind == "lsl":
        return __import__("gaitcast.online.sources.lsl", fromlist=["LslSource"]).LslSource(
            target, resolve_timeout_s=_float(spec, "timeout", o.get("timeout", "5")),
            lsl_config=lsl_config)
    faults = ReplayFaults()
    if "stall" in o:
        faults.stall_at_s, faults.stall_s = _span(spec, "stall", o["stall"])
    if "nan" in o:
        faults.nan_at_s, faults.nan_s = _span(spec, "nan", o["nan"])
    rec = load_recording(target, o.get("recording"))
    return ReplaySource(rec, speed=_float(spec, "speed", o.get("speed", "1")),
                        block_ms=_float(spec, "block_ms", o.get("block_ms", "10")), faults=faults,
                        start_s=_float(spec, "start", o.get("start", "0")),
                        duration_s=_float(spec, "duration", o["duration"]) if "duration" in o else None)
