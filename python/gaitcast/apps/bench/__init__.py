"""Benchmarks. Each module adds `gaitcast bench <name>`; every one takes `--json FILE`."""
