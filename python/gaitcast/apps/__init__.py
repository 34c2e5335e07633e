"""Applications that combine the runtime, training and the simulator: the demo, calibration, and the
benchmarks. Nothing below this layer imports it (tests/test_import_contract.py)."""
