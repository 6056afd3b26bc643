"""The numbers and tables of README.md and BENCHMARKS.md equal the files they come from."""

import re

import pytest

from sigqd_utils.plumbing.provenance import ROOT
from sigqd_utils.presentation import docs


@pytest.mark.parametrize("name", docs.FILES)
def test_generated_blocks_match_their_files(name):
    text = (ROOT / name).read_text()
    if name in ("README.md", "BENCHMARKS.md"):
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


# the front door (README.md) and the manual (docs/): readable as text, no history

HISTORY = re.compile(r"\bissues? \d+|\bsessions? \d+|\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*\d)"
                     r"[0-9a-f]{7,40}\b", re.I)
MARKERS = re.compile(r"<!-- from: [^>]*-->|<!-- end -->")


def test_the_readme_is_a_front_door():
    text = (ROOT / "README.md").read_text()
    lines = text.splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines (at most 250)"
    marked = sum(len(m) for m in MARKERS.findall(text))
    assert marked <= 0.02 * len(text), f"markers are {marked / len(text):.1%} of README.md"
    long = [n for n, line in enumerate(lines, 1) if len(line) > 120 and not line.startswith("|")]
    assert not long, f"README.md lines over 120 characters outside tables: {long}"
    widest = max(line.count("|") - 1 for line in lines if line.startswith("|"))
    assert widest <= 8, f"a README table has {widest} columns (at most 8)"
    for name in ("docs/tutorial.md", "docs/index.md", "LICENSE", "CITATION.cff",
                 "CHANGELOG.md", "CONTRIBUTING.md"):
        assert (ROOT / name).exists(), f"{name} is missing"


@pytest.mark.parametrize("name", ["README.md", *sorted(
    str(p.relative_to(ROOT)) for p in (ROOT / "docs").glob("*.md"))])
def test_the_manual_has_no_development_history(name):
    """Issue numbers, work sessions and commit hashes belong in CHANGELOG.md and git."""
    found = [m[0] for m in HISTORY.finditer((ROOT / name).read_text())]
    assert not found, f"{name} carries development history: {found[:5]}"


def test_what_the_readme_names_exists():
    """Every `make X` target and `sigqd X` subcommand, and every local link of README.md."""
    from sigqd_utils.workflow import cli
    text = (ROOT / "README.md").read_text()
    targets = set(re.findall(r"(?m)^([a-z][a-z-]*):", (ROOT / "Makefile").read_text()))
    for target in re.findall(r"\bmake ([a-z][a-z-]*)", text):
        assert target in targets, f"README names `make {target}`, which the Makefile lacks"
    for sub in re.findall(r"(?:`|bin/)sigqd ([a-z]+)\b", text):
        assert sub in cli.COMMANDS, f"README names `sigqd {sub}`, which the CLI lacks"
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if not re.match(r"[a-z]+:", target):
            assert (ROOT / target).exists(), f"README links to {target}, which is missing"


def test_the_site_says_which_steps_a_profile_leaves_out(tmp_path):
    """The quick profile runs no step 11: its site lists the notebooks it has and says so."""
    from sigqd_utils.workflow import book
    from sigqd_utils.workflow.steps import CHECKOUT, Project
    sandbox = Project(root=tmp_path, params=CHECKOUT.params)
    quick = [s.name for s in sandbox.profile_steps(sandbox.load_profile("quick"))]
    assert "11_generalise" not in quick
    toc = book.index_toc("quick", {s: tmp_path / f"{s}.ipynb" for s in quick},
                         ["results.md", "tutorial.md"], sandbox)
    assert "does not run 11_generalise" in toc and "notebooks/10_challenge" in toc
    assert "\nresults\ntutorial\n" in toc


def test_the_module_table_is_the_package_with_its_docstrings():
    table = docs.module_table(ROOT / "sigqd_utils")
    rows = [line.split(" | ") for line in table.splitlines()[2:]]
    from sigqd_utils.plumbing.modules import LAYERS
    expected = {(layer, p.stem) for layer in LAYERS
                for p in (ROOT / "sigqd_utils" / layer).glob("*.py") if p.name != "__init__.py"}
    assert {(r[0].strip("| `"), r[1].strip("`")) for r in rows} == expected
    assert all(r[2].strip(" |") for r in rows), "a module without a docstring"
    assert docs.first_sentence("One. Two.\n\nThree.") == "One."


@pytest.mark.parametrize("name", sorted(str(p.relative_to(ROOT))
                                        for p in (ROOT / "docs").glob("*.md")))
def test_a_docs_page_reads_as_text(name):
    """Numbers come in whole blocks or tables, not one marker per number; lines stay short."""
    text = (ROOT / name).read_text()
    marked = sum(len(m) for m in MARKERS.findall(text))
    assert marked <= 0.02 * len(text), f"markers are {marked / len(text):.1%} of {name}"
    fence, long = False, []
    for n, line in enumerate(text.splitlines(), 1):
        fence ^= line.startswith("```")
        if not fence and len(line) > 120 and not line.startswith("|"):
            long.append(n)
    assert not long, f"{name}: lines over 120 characters outside tables: {long}"
    widest = max([line.count("|") - 1 for line in text.splitlines() if line.startswith("|")]
                 or [0])
    assert widest <= docs.COLUMNS, f"{name}: a table of {widest} columns"


def test_a_wide_generated_table_is_transposed_or_split():
    wide = ["| k | " + " | ".join(f"c{i}" for i in range(10)) + " |", "|" + "---|" * 11,
            "| a | " + " | ".join(str(i) for i in range(10)) + " |"]
    transposed = docs.narrow(["before", *wide, "after"])
    assert transposed[0] == "before" and transposed[-1] == "after"
    assert transposed[1] == "| k | a |" and transposed[3] == "| c0 | 0 |"
    long = wide + [f"| r{j} | " + " | ".join("x" * 10) + " |" for j in range(9)]
    split = docs.narrow(long)
    tables = [t for t in "\n".join(split).split("\n\n")]
    assert len(tables) == 2 and all(line.count("|") - 1 <= docs.COLUMNS
                                    for line in split if line.startswith("|"))
    assert split[0] == "| k | c0 | c1 | c2 | c3 | c4 | c5 | c6 |"
