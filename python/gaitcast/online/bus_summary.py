"""The CAN bus line of a session summary: bus state, its events and the recoveries (docs/protocol.md,
"Bus state and recovery")."""
from __future__ import annotations

_KINDS = (("bus_error_frames", "error frames"), ("bus_error_warning", "error warning"),
          ("bus_error_passive", "error-passive"), ("bus_off", "bus-off"),
          ("bus_adapter_gone", "adapter gone"), ("bus_reopened", "re-opened"),
          ("bus_reopen_failed", "re-open failed"))


def sink_bus_summary(link) -> dict | None:
    """{state, counts, reopens, transitions} of a CAN link; None for other links."""
    health = getattr(link, "health", None)
    if health is None:
        return None
    errs = link.stats.errors
    return {**health.as_dict(), "counts": {k: int(errs.get(k, 0)) for k, _ in _KINDS}}


def bus_line(summary: dict) -> str | None:
    """One line for the printed summary, or None when the session had no CAN bus."""
    bus = summary.get("bus")
    if not bus:
        return None
    counts = bus.get("counts", {})
    parts = [f"{name} {counts.get(k, 0)}" for k, name in _KINDS]
    recov = int(bus.get("reenables", 0))
    return f"  CAN bus: {bus.get('state')} at the end; {', '.join(parts)}; re-enables after a safe state {recov}"
