"""Grid declaration, expansion (collapsed axes) and config hashing."""
import pytest

from gaitcast.errors import ConfigError
from gaitcast.evaluation import grid


def test_expand_collapses_axes_that_do_not_apply(multi_trial):
    ds, path = multi_trial
    spec = grid.make_spec(data=str(path), models=["mean", "ridge", "proposed"], variants=["ABC", "A"],
                          thresholds=["q1", "mean"], target_trials=[0, 1], seeds=[0])
    units = grid.expand(spec, ds, "fp")
    count = lambda **kw: sum(all(u[k] == v for k, v in kw.items()) for u in units)  # noqa: E731
    # mean/ridge: no variants, no thresholds -> 2 k x 3 folds each
    assert count(model="mean") == 6 and count(model="ridge") == 6
    assert {u["variant"] for u in units if u["model"] == "ridge"} == {"-"}
    # proposed ABC uses the mask: 2 thresholds x 2 k x 3; variant A does not: 1 x 2 x 3
    assert count(model="proposed", variant="ABC") == 12 and count(model="proposed", variant="A") == 6
    assert {u["threshold"] for u in units if u["variant"] == "A"} == {"-"}
    assert len({u["hash"] for u in units}) == len(units) == 30


def test_hash_is_stable_and_sensitive(multi_trial):
    ds, path = multi_trial
    spec = grid.make_spec(data=str(path), models=["ridge"], target_trials=[1], seeds=[0, 1])
    a = grid.expand(spec, ds, "fp")
    b = grid.expand(spec, ds, "fp")
    assert [u["hash"] for u in a] == [u["hash"] for u in b]
    assert len({u["hash"] for u in a}) == 6  # seeds differ
    moved = dict(a[0], data="/elsewhere/data")  # the same data at another path: the same unit
    assert grid.unit_hash(moved) == grid.unit_hash(a[0])
    assert grid.unit_hash(dict(a[0], fingerprint="other")) != grid.unit_hash(a[0])
    assert grid.unit_hash(dict(a[0], epochs=3)) != grid.unit_hash(a[0])


def test_fingerprint_follows_the_samples(multi_trial):
    from gaitcast.data import Dataset, Recording

    ds, _ = multi_trial
    r = ds[0]
    emg = r.emg.copy()
    emg[5, 0] += 1.0
    changed = Dataset([Recording(emg, r.emg_fs, r.angle, r.angle_fs, r.channels, r.subject, r.trial,
                                 r.speed_kmh)] + ds.recordings[1:])
    assert grid.fingerprint(changed) != grid.fingerprint(ds) == grid.fingerprint(ds)


def test_toml_declaration_and_command_line_override(tmp_path, multi_trial):
    _, path = multi_trial
    f = tmp_path / "g.toml"
    f.write_text(f'[grid]\ndata = "{path}"\nmodels = ["ridge", "mean"]\ntarget_trials = [0, 1, 2]\n'
                 'thresholds = ["q1", "mean", "q3"]\n[grid.train]\nlr = 0.001\n')
    spec = grid.make_spec(grid.load_toml(f), target_trials=[1])
    assert spec.models == ["ridge", "mean"] and spec.target_trials == [1] and spec.train == {"lr": 0.001}
    f.write_text('[grid]\nmodel = ["ridge"]\n')
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['model'\]"):
        grid.load_toml(f)
    with pytest.raises(ConfigError, match="not found"):
        grid.load_toml(tmp_path / "missing.toml")


@pytest.mark.parametrize("kw,msg", [
    (dict(data=""), "no dataset"),
    (dict(protocol="kfold"), "unknown protocol"),
    (dict(thresholds=["q2x"]), "unknown threshold"),
    (dict(models=["proposed"], variants=["AX"]), "unknown switch"),
    (dict(target_trials=[-1]), ">= 0"),
    (dict(models=[]), "models is empty"),
])
def test_bad_grids_are_refused(kw, msg):
    with pytest.raises(ConfigError, match=msg):
        grid.make_spec(**{"data": "x", **kw})


def test_unknown_model_named_with_the_choices():
    from gaitcast.evaluation.models import resolve

    with pytest.raises(ConfigError, match="unknown model 'rige'.*ridge"):
        resolve("rige")


def test_grid_parts_are_a_union_of_sub_grids(tmp_path, multi_trial):
    ds, path = multi_trial
    f = tmp_path / "g.toml"
    f.write_text(f'[grid]\ndata = "{path}"\nmodels = ["ridge"]\ntarget_trials = [0, 1]\n'
                 '[[grid.part]]\nmodels = ["ridge", "mean"]\n'
                 '[[grid.part]]\nmodels = ["ridge"]\ntarget_trials = [2]\nsubjects = ["S01"]\n')
    spec = grid.make_spec(grid.load_toml(f))
    units = grid.expand(spec, ds, "fp")
    # part 1: 2 models x 2 k x 3 subjects; part 2: ridge k=2 on S01 only
    assert len(units) == 12 + 1 and len({u["hash"] for u in units}) == 13
    f.write_text(f'[grid]\ndata = "{path}"\n[[grid.part]]\nprotocol = "trials"\n')
    with pytest.raises(ConfigError, match="cannot vary between parts"):
        grid.make_spec(grid.load_toml(f))
