"""`gaitcast run` as an application: a bundle, a source and a sink opened, the online session run,
everything closed again. `can:virtual` starts the simulated actuator in this process (python-can's
virtual bus cannot leave it). The CLI only parses arguments and prints the summary."""
from __future__ import annotations

from pathlib import Path

from gaitcast.online.keep_awake import KeepAwake
from gaitcast.online.session import OnlineSession
from gaitcast.online.sinks import TargetSink
from gaitcast.online.sources import open_source
from gaitcast.online.zero import read_zero
from gaitcast.runtime import Runtime


def run_online(bundle, source_spec: str, sink_spec: str, log, *, duration_s=None, margin_ms: float = 5.0,
               device_log=None, lsl_config=None, link_options: dict | None = None, zero_file=None,
               realtime: bool = True, keep_cpus_awake: bool = False, progress=None, meta=None) -> dict:
    """Run one online session and return its summary (also in LOG/session.json)."""
    rt = Runtime(bundle)
    source = open_source(source_spec, lsl_config=lsl_config)
    Path(log).mkdir(parents=True, exist_ok=True)
    sink = sim = awake = None
    try:
        spec = sink_spec
        if spec == "can:virtual" or spec.startswith("can:virtual:"):
            from gaitcast.apps.simulator import InProcessCanSimulator  # deferred: the simulator, for can:virtual only

            sim = InProcessCanSimulator(Path(log) / "device", channel=spec[len("can:virtual:"):] or "gaitcast")
            spec = sim.sink_spec
            device_log = device_log or str(sim.target_log)
            print(f"run: can:virtual is in-process only: the exoskeleton simulator runs on channel "
                  f"{sim.channel!r} in this process (its latency is not a separate device's; "
                  f"use can:slcan over a pty for that)", flush=True)
        opts = dict(link_options or {})
        if zero_file:
            opts = {**read_zero(zero_file), **opts}
        sink = TargetSink(spec, can_log=f"{log}/can.log", **opts)
        session = OnlineSession(rt, source, sink, log, duration_s=duration_s, margin_ms=margin_ms,
                                device_log=device_log, realtime_priority=80 if realtime else 0,
                                progress=progress, meta=meta)
        if keep_cpus_awake:
            awake = KeepAwake().start()
        print(f"run: {source.name} ({len(source.channels)} ch at {source.fs:g} Hz) -> {bundle} -> "
              f"{sink_spec}; log {log}", flush=True)
        return session.run()
    finally:
        if awake is not None:
            awake.stop()
        if sink is not None:
            sink.close()
        if sim is not None:
            sim.stop()
        source.close()
