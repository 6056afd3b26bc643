"""The numbers and tables of README.md and BENCHMARKS.md equal the files they come from."""

import pytest

from sigqd_utils.plumbing.provenance import ROOT
from sigqd_utils.presentation import docs


@pytest.mark.parametrize("name", docs.FILES)
def test_generated_blocks_match_their_files(name):
    text = (ROOT / name).read_text()
    assert docs.BLOCK.search(text), f"{name} has no generated blocks"
    _, stale = docs.render(text)
    assert not stale, f"stale blocks in {name}: {stale}; run make docs"


def test_render_refills_a_stale_block(tmp_path):
    (tmp_path / "t.md").write_text("# Title\n\n## Part\n| a |\n|---|\n| 1 |\n")
    text = "before\n<!-- from: t.md -->\nold\n<!-- end -->\nafter\n"
    new, stale = docs.render(text, root=tmp_path)
    assert stale == ["t.md"]
    assert new == ("before\n<!-- from: t.md -->\n#### Part\n| a |\n|---|\n| 1 |\n"
                   "<!-- end -->\nafter\n")
    assert docs.render(new, root=tmp_path)[1] == []


def test_a_number_in_a_sentence_comes_from_its_csv_row_or_json_key(tmp_path):
    (tmp_path / "t.csv").write_text("population,robustness_score\nRL-All,183962.0\n")
    (tmp_path / "t.json").write_text('{"a": {"b": [1.5, 2.25]}}')
    text = ("RL-All scores <!-- from: t.csv#RL-All.robustness_score -->1<!-- end --> and "
            "<!-- from: t.json#a.b.1 -->x<!-- end -->.")
    new, stale = docs.render(text, root=tmp_path)
    assert stale == ["t.csv#RL-All.robustness_score", "t.json#a.b.1"]
    assert "-->183,962<!--" in new and "-->2.25<!--" in new
    with pytest.raises(ValueError, match="t.csv#Nope.robustness_score: no such value"):
        docs.render("<!-- from: t.csv#Nope.robustness_score -->1<!-- end -->", root=tmp_path)
