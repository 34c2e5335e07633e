"""The paper's protocol (`protocol = "paper"`): the target's k trials train steps 1-2, none is
tested, there is no calibration part (no step 3), and the test part is `loso`'s for the same k."""
import pytest

from gaitcast.data import WindowSpec
from gaitcast.evaluation import cell, grid, protocols

SPEC = WindowSpec(1.0, 0.05, 0.05)


def keys(recs):
    return sorted(r.key for r in recs)


def test_paper_puts_the_target_trials_in_training_and_none_in_test(multi_trial):
    ds, _ = multi_trial
    for k in (0, 1, 2):
        paper = protocols.make_splits(ds, "paper", k=k, spec=SPEC)
        loso = protocols.make_splits(ds, "loso", k=k, spec=SPEC)
        for p, lo in zip(paper, loso):
            assert p.fold == lo.fold and p.target == lo.target
            assert p.calib == []                                        # no step 3
            own = [r for r in p.train if r.subject == p.target]
            assert keys(own) == keys(lo.calib) and len(own) == 2 * k    # the k trials per speed train
            assert keys(p.test) == keys(lo.test)                        # the same test part as loso
            assert not set(keys(p.train)) & set(keys(p.test))           # none of them is tested
            assert p.notes["target_trials_in_training"] == 2 * k


def test_paper_on_one_recording_trains_on_the_calibration_pieces(one_recording):
    ds, _ = one_recording
    for p in protocols.make_splits(ds, "paper", k=2, spec=SPEC):  # make_splits runs check_disjoint
        own = [r for r in p.train if r.subject == p.target]
        assert len(own) == 1 and p.calib == []
        _, a, b = protocols.source_range(own[0])
        _, ta, _ = protocols.source_range(p.test[0])
        assert a == 0 and b + 1000 <= ta                                # at least a window apart


def test_paper_leaves_out_target_pieces_without_a_gait_cycle_and_says_so(one_recording):
    """UCI's 8A: its calibration part holds no complete gait cycle. Under the paper's protocol those
    pieces cannot be labelled for training, so every model trains without them (before: every unit
    of that target failed with 'no gait cycles found'); loso still hands them to step 3."""
    from dataclasses import replace

    import numpy as np

    from gaitcast.data.recording import Dataset

    ds, _ = one_recording
    target = ds.recordings[0]
    angle = np.array(target.angle, copy=True)
    angle[: int(0.35 * angle.size)] = 20.0                 # standing still through the calibration part
    flat = Dataset([replace(target, angle=angle)] + ds.recordings[1:], ds.manifest)
    p = next(s for s in protocols.make_splits(flat, "paper", k=2, spec=SPEC) if s.target == target.subject)
    lo = next(s for s in protocols.make_splits(flat, "loso", k=2, spec=SPEC) if s.target == target.subject)
    assert [r for r in p.train if r.subject == p.target] == [] and p.calib == []
    assert p.notes["target_trials_in_training"] == 0
    assert p.notes["target_trials_without_gait_cycle"] == [r.key for r in lo.calib] and len(lo.calib) >= 1
    assert keys(p.test) == keys(lo.test)
    other = next(s for s in protocols.make_splits(flat, "paper", k=2, spec=SPEC) if s.target != target.subject)
    assert "target_trials_without_gait_cycle" not in other.notes


def test_grid_expands_the_paper_protocol_over_target_trials(multi_trial):
    ds, path = multi_trial
    spec = grid.make_spec(data=str(path), protocol="paper", models=["ridge"], target_trials=[0, 1])
    units = grid.expand(spec, ds, "fp")
    assert sorted({u["target_trials"] for u in units}) == [0, 1]
    assert {u["protocol"] for u in units} == {"paper"}


def _unit(path, target="S01"):
    return {"data": str(path), "format": None, "protocol": "paper", "calib_fraction": 0.3, "gap_s": None,
            "folds": None, "window_s": 1.0, "stride_s": 0.05, "horizon_s": 0.05, "model": "ridge",
            "variant": "-", "threshold": "-", "target_trials": 1, "seed": 0, "epochs": None, "train": {},
            "fold": target, "target": target}


@pytest.fixture(scope="module")
def changed(one_recording, tmp_path_factory):
    from test_leakage import altered  # the leakage test's data surgery
    ds, path = one_recording
    d = tmp_path_factory.mktemp("paper")
    return {"orig": path, "test_changed": altered(ds, d / "t", "S01", 0.35),
            "calib_changed": altered(ds, d / "c", "S01", 0.0, 0.08)}


def test_paper_protocol_learns_from_the_target_trials_and_not_its_test_part(changed, helpers_on_path):
    runs = {}
    for name, path in changed.items():
        res = cell.execute(_unit(path))
        assert res["ok"], res.get("traceback")
        runs[name] = res
    assert runs["orig"]["n_calib"] == 0
    assert runs["test_changed"]["state_digest"] == runs["orig"]["state_digest"]    # test part unseen
    assert runs["calib_changed"]["state_digest"] != runs["orig"]["state_digest"]   # its trials train
