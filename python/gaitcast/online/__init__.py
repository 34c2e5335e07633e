"""The online system: sEMG in, a knee-angle target out every 50 ms, and a record of how late it was.

Sources (`sources`) deliver raw sample blocks stamped at arrival; the session loop (`session`) hands
them to the runtime, sends each prediction through a sink over `gaitcast.link`, collects telemetry,
and writes a session log (`session_log`) from which `report` draws the figures. `lsl_env` keeps Lab
Streaming Layer on this machine; `demo` runs the whole chain on synthetic data with the simulator.
"""
