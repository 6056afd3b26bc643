"""The README's generated blocks equal the files they come from."""

from sigqd_utils import docs
from sigqd_utils.provenance import ROOT


def test_readme_blocks_match_their_files():
    text = (ROOT / "README.md").read_text()
    assert docs.BLOCK.search(text), "README.md has no generated blocks"
    _, stale = docs.render(text)
    assert not stale, f"stale README blocks: {stale}; run python -m sigqd_utils.docs"


def test_render_refills_a_stale_block(tmp_path):
    (tmp_path / "t.md").write_text("# Title\n\n## Part\n| a |\n|---|\n| 1 |\n")
    text = "before\n<!-- from: t.md -->\nold\n<!-- end -->\nafter\n"
    new, stale = docs.render(text, root=tmp_path)
    assert stale == ["t.md"]
    assert new == ("before\n<!-- from: t.md -->\n#### Part\n| a |\n|---|\n| 1 |\n"
                   "<!-- end -->\nafter\n")
    assert docs.render(new, root=tmp_path)[1] == []
