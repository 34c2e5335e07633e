"""The steal sampler's own process (run by path with `python -S`, imports nothing of gaitcast):

    steal_child.py STAT_PATH PERIOD_S LOOP_CPU|- OUT_FILE [CPU,CPU... [FIFO_PRIORITY]]

Every PERIOD_S it appends "t_us total_ticks loop_ticks" (CLOCK_MONOTONIC µs, /proc/stat's steal
column for all CPUs and for LOOP_CPU) to OUT_FILE; on SIGTERM (or when its parent is gone) it
appends "# cpu_ns N" (its own CPU time; "# start_cpu_ns" is its start-up's) and exits. A process
of its own, off the loop's CPU, at SCHED_FIFO 1 where allowed (else SCHED_OTHER; "# policy" says
which): it never holds the session's GIL, so it cannot delay the loop's or the reader's threads
however the kernel schedules it.
"""
import os
import signal
import sys
import time

STEAL = 8   # "cpuN user nice system idle iowait irq softirq steal ..." (proc(5))


def main(argv):
    path, period, cpu, out = argv[1], float(argv[2]), argv[3], argv[4]
    rt = int(argv[6]) if len(argv) > 6 else 0
    policy = "SCHED_OTHER"
    try:
        # Never the parent's priority. SCHED_FIFO 1 (below every session thread and the simulator)
        # where allowed: then no ordinary process delays it, so a gap between its samples is time
        # its CPU was unavailable to real-time work (host or kernel), not a busy machine.
        if rt > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt))
                policy = f"SCHED_FIFO {rt}"
            except OSError:
                os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        else:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        if len(argv) > 5 and argv[5]:
            os.sched_setaffinity(0, {int(c) for c in argv[5].split(",")})
    except (AttributeError, OSError):
        pass
    keys = [b"cpu"] + ([b"cpu" + cpu.encode()] if cpu != "-" else [])
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    parent = os.getppid()
    fd = os.open(path, os.O_RDONLY)
    w = os.open(out, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    os.write(w, b"# policy %s\n# start_cpu_ns %d\n" % (policy.encode(), time.process_time_ns()))
    next_t = time.monotonic()
    while not stop and os.getppid() == parent:
        t = time.monotonic_ns() // 1000
        vals = {}
        for ln in os.pread(fd, 1 << 16, 0).split(b"\n"):
            if not ln.startswith(b"cpu"):
                break                          # the cpu lines come first (offline CPUs absent)
            parts = ln.split(None, STEAL + 1)
            if parts[0] in keys and len(parts) > STEAL:
                vals[parts[0]] = parts[STEAL]
        if len(vals) < len(keys):
            os.write(w, b"# error no steal figure\n")
            break
        os.write(w, b"%d %s %s\n" % (t, vals[keys[0]], vals[keys[-1]]))
        next_t += period
        time.sleep(max(0.0, next_t - time.monotonic()))
    os.write(w, b"# cpu_ns %d\n" % time.process_time_ns())
    os.close(w)


if __name__ == "__main__":
    main(sys.argv)
