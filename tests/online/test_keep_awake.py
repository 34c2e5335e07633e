"""KeepAwake: one SCHED_IDLE busy loop per CPU while it is held, none left after."""
import os

from gaitcast.online.keep_awake import KeepAwake


def test_one_idle_spinner_per_cpu_and_none_left_after():
    cpus = sorted(os.sched_getaffinity(0))
    with KeepAwake() as k:
        assert k.cpus == cpus and k.running == len(cpus)
        pids = [p.pid for p in k._procs]
        # each spinner set its own policy and CPU (poll until it has started)
        import time
        for pid, cpu in zip(pids, cpus):
            for _ in range(200):
                if os.sched_getscheduler(pid) == os.SCHED_IDLE and os.sched_getaffinity(pid) == {cpu}:
                    break
                time.sleep(0.01)
            assert os.sched_getscheduler(pid) == os.SCHED_IDLE and os.sched_getaffinity(pid) == {cpu}
    assert k.running == 0
    for pid in pids:
        assert not os.path.exists(f"/proc/{pid}") or open(f"/proc/{pid}/stat").read().split()[2] in "ZX"
