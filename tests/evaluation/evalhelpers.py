"""Models for the grid-machinery tests, loaded by the runner as "evalhelpers:NAME" (real ridge fits,
with a controlled failure or interruption on one fold)."""
import os

from gaitcast.evaluation.ridge import fit_ridge


def ridge_failing_on_s02(task):
    if task.calib and task.calib[0].subject == "S02" or any(r.subject == "S02" for r in task.calib):
        raise ValueError("deliberate failure for S02")
    if not task.calib and "S02" not in {r.subject for r in task.train}:
        raise ValueError("deliberate failure for S02")
    return fit_ridge(task)


def ridge_interrupted_on_s02(task):
    """Ctrl-C while the S02 fold trains, when GAITCAST_TEST_INTERRUPT is set."""
    if os.environ.get("GAITCAST_TEST_INTERRUPT") and "S02" not in {r.subject for r in task.train}:
        raise KeyboardInterrupt
    return fit_ridge(task)


def ridge_blocking_on_s02(task):
    """Blocks while the S02 fold trains when GAITCAST_TEST_BLOCK names a file that does not exist:
    the test kills the process there, as a lab's job is killed mid-unit."""
    import time
    from pathlib import Path

    flag = os.environ.get("GAITCAST_TEST_BLOCK")
    if flag and "S02" not in {r.subject for r in task.train}:
        Path(flag + ".reached").write_text("1")
        while not Path(flag).exists():
            time.sleep(0.05)
    return fit_ridge(task)
