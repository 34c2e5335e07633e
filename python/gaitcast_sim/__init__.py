"""gaitcast's firmware simulator: the portable C firmware core plus an emulated knee joint on a
real serial (pty) or CAN interface. `Simulator("uart", ...)` or `Simulator("can", ...)`."""


def __getattr__(name):
    if name in ("Simulator", "UartSimulator", "CanSimulator", "Faults", "SpawnedSimulator"):
        from gaitcast_sim import simulator  # deferred: the simulator, only when one is started
        return getattr(simulator, name)
    raise AttributeError(f"module 'gaitcast_sim' has no attribute {name!r}")


__all__ = ["Simulator", "UartSimulator", "CanSimulator", "Faults", "SpawnedSimulator"]
