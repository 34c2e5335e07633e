"""results_doc --section: a TOML's runs go between its marker comments, replaced on a rerun, and a
full render keeps them."""
from gaitcast.apps.results_doc import SECTION, splice


def test_splice_appends_then_replaces_only_its_own_section():
    doc = "# Results\n\nbody\n"
    once = splice(doc, "experiments/a.toml", "## A\n\nfirst\n")
    assert once.startswith("# Results\n\nbody\n") and "first" in once
    both = splice(once, "experiments/b.toml", "## B\n\nother\n")
    again = splice(both, "experiments/a.toml", "## A\n\nsecond\n")
    assert "first" not in again and "second" in again and "other" in again
    assert again.index("second") < again.index("other")           # replaced in place
    assert [m.group(1) for m in SECTION.finditer(again)] == ["experiments/a.toml", "experiments/b.toml"]
