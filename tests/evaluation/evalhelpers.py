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
