"""JupyterLab and Voilà in a real browser: a JupyterLab server (the project's kernel, a free
loopback port, copies of the notebooks in a temporary folder) driven by Playwright in
Debian's Chromium. The explorer on the committed paper results and 05_robustness on the
committed quick results run with all their cells, show their figures, and the explorer
answers clicks; the same for the explorer served by Voilà. Screenshots go to
build/artifacts/ (git-ignored)."""

import json
import shutil
from pathlib import Path

import pytest

from sigqd_utils.evaluation.robustness import load_return_grids
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import ROOT
from sigqd_utils.presentation import browser

ARTEFACTS = ROOT / "build" / "artifacts"

if not Path(browser.CHROMIUM).exists():
    pytest.skip(f"browser tests need Chromium at {browser.CHROMIUM}: apt-get install chromium "
                f"(make e2e installs it)", allow_module_level=True)


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    root = tmp_path_factory.mktemp("lab")
    for name in ("explore.ipynb", "05_robustness.ipynb"):
        shutil.copy(browser.NOTEBOOKS / name, root / name)
    with browser.jupyterlab(root, ARTEFACTS / "jupyterlab.log") as (base, token):
        yield root, lambda nb: (base, token, nb)


@pytest.fixture
def page():
    with browser.chromium() as p:
        yield p


def paper_grid():
    return load_return_grids(layout.profile_dir("paper") / layout.RETURN_GRIDS)[1]


def test_05_run_by_hand_in_jupyterlab_shows_its_figures_and_writes_to_scratch(lab, page):
    root, url = lab
    quick = layout.profile_dir("quick")
    before = {p: p.stat().st_mtime_ns for p in quick.rglob("*") if p.is_file()}
    browser.run_all_cells(page, *url("05_robustness.ipynb"))
    assert browser.errors(root / "05_robustness.ipynb") == []
    images = page.eval_on_selector_all(
        ".jp-OutputArea-output img", "xs => xs.map(i => i.complete && i.naturalWidth > 0)")
    saved = json.loads((root / "05_robustness.ipynb").read_text())
    figures = sum("image/png" in o.get("data", {}) for c in saved["cells"]
                  for o in c.get("outputs", []))
    assert figures >= 6 and len(images) >= figures and all(images)  # inline, rendered
    page.screenshot(path=str(ARTEFACTS / "lab_05_robustness.png"))
    assert (ROOT / "data" / layout.SCRATCH / "05_robustness" / "return_grids.npz").exists()
    assert {p: p.stat().st_mtime_ns for p in quick.rglob("*") if p.is_file()} == before


def test_the_explorer_in_jupyterlab_runs_draws_and_answers_clicks(lab, page):
    root, url = lab
    browser.run_all_cells(page, *url("explore.ipynb"))
    assert browser.errors(root / "explore.ipynb") == []
    drawn = browser.drawn_canvases(page, at_least=8)
    assert len(drawn) >= 8, drawn  # heat map, team, return grids, rollout, signature, PCA, grid,
    # history
    check_answers(page, "lab")


def test_the_explorer_as_a_voila_app(page):
    with browser.voila(browser.NOTEBOOKS / "explore.ipynb", ARTEFACTS / "voila.log") as url:
        page.goto(url, timeout=120_000)
        page.wait_for_selector(".sigqd-agent", state="attached", timeout=120_000)
        check_answers(page, "voila")
        assert "Traceback" not in page.inner_text("body")
        assert len(browser.drawn_canvases(page, at_least=8)) >= 8


def check_answers(page, name):
    done = browser.exercise_explorer(page, paper_grid(), ARTEFACTS / f"explorer_{name}")
    cell = done["click_cell"]
    assert cell["after"][".sigqd-cell"].startswith("cell g = 7.5 m/s², l = 0.75 m")
    assert cell["after"][".sigqd-agents"] != cell["before"][".sigqd-agents"]
    assert "at g = 7.5 m/s², l = 0.75 m" in cell["after"][".sigqd-agent"]
    chosen = done["choose_agent"]["after"][".sigqd-agent"]
    second = cell["after"][".sigqd-agents"].splitlines()[1].split(":")[0].replace("\xa0", " ")
    assert chosen.startswith(second), (chosen, second)
    assert done["click_pca"]["after"][".sigqd-agent"].startswith("CVT-Sig #")
    team = done["choose_team"]["after"][".sigqd-team-text"]
    assert team.startswith("the greedy team of 1 CVT-Sig agents"), team
    from sigqd_utils.analysis.results import available_profiles, profile_environment
    others = sorted({profile_environment(p) for p in available_profiles()} - {"CartPole-v1"})
    if others:  # the environment menu: CartPole first, then the others with results
        switched = done["choose_environment"]["after"]
        assert "of profile" in switched[".sigqd-status"]
        assert switched[".sigqd-agent"] != done["choose_environment"]["before"][".sigqd-agent"]
