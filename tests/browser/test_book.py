"""The site (`make book`) in a real browser: built on the smoke profile, opened in Chromium,
every page loads, every image renders, no link is broken, notebook pages show their figures."""

import json
import threading
from functools import partial
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path
from urllib.parse import urldefrag, urljoin, urlparse
from urllib.request import urlopen

import pytest

from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import ROOT
from sigqd_utils.presentation.browser import CHROMIUM
from sigqd_utils.workflow import book
from sigqd_utils.workflow.steps import CHECKOUT, PipelineError, Project

ARTEFACTS = ROOT / "build" / "artifacts"  # screenshots of the test (git-ignored)

if not Path(CHROMIUM).exists():
    pytest.skip(f"browser tests need Chromium at {CHROMIUM}: apt-get install chromium "
                f"(make e2e installs it)", allow_module_level=True)


@pytest.fixture(scope="module")
def site(tmp_path_factory, smoke_run):
    """The smoke profile's site (from the session's run of it), served on a free loopback
    port."""
    out = tmp_path_factory.mktemp("book") / "smoke"
    index = book.build("smoke", out)
    handler = partial(SimpleHTTPRequestHandler, directory=str(out))
    handler.log_message = lambda *a: None
    server = ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield f"http://127.0.0.1:{server.server_port}/", index
    server.shutdown()


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        yield chromium
        chromium.close()


def crawl(browser, root: str):
    """Visit every page of the site at ``root`` reachable from its front page -> {url: facts}."""
    view = browser.new_page(viewport={"width": 1280, "height": 900})
    todo, pages = [urljoin(root, "index.html")], {}
    while todo:
        url = todo.pop()
        if url in pages:
            continue
        response = view.goto(url)
        assert response is not None and response.ok, url
        view.wait_for_load_state("load")
        images = view.eval_on_selector_all(
            "article img", "xs => xs.map(i => [i.src, i.complete && i.naturalWidth > 0])")
        links = view.eval_on_selector_all("a[href]", "xs => xs.map(a => a.href)")
        pages[url] = dict(images=images, title=view.title())
        name = urlparse(url).path.strip("/").replace("/", "_") or "index"
        ARTEFACTS.mkdir(parents=True, exist_ok=True)
        view.screenshot(path=str(ARTEFACTS / f"book_{name}.png"))
        for link in links:
            target = urldefrag(link)[0]
            if not target.startswith(root) or target in pages:
                continue
            if target.endswith(".html") or target.endswith("/"):
                todo.append(target)
            else:  # a download or a source file: it must exist
                with urlopen(target) as r:
                    assert r.status == 200, target
    view.close()
    return pages


def test_every_page_loads_with_its_images_and_links(site, browser):
    root, _ = site
    pages = crawl(browser, root)
    names = {urlparse(u).path.rsplit("/", 1)[-1] for u in pages}
    steps = CHECKOUT.profile_steps(CHECKOUT.load_profile("smoke"))
    assert {f"{s.name}.html" for s in steps} <= names
    assert {"results.html", "tutorial.html", "design.html", "BENCHMARKS.html"} <= names
    for url, facts in pages.items():
        bad = [src for src, ok in facts["images"] if not ok]
        assert not bad, f"{url}: images that do not render: {bad}"
    data_dir, _ = CHECKOUT.dirs_for("smoke", CHECKOUT.load_profile("smoke"))
    for step in steps:
        cells = json.loads((data_dir / layout.EXECUTED / f"{step.name}.ipynb").read_text())
        figures = sum("image/png" in o.get("data", {}) for c in cells["cells"]
                      for o in c.get("outputs", []))
        shown = [f for u, f in pages.items() if u.endswith(f"{step.name}.html")][0]
        assert len(shown["images"]) >= figures, (step.name, figures, shown["images"])
        assert figures or step.name == "06_table1", f"{step.name} shows no figure"


def test_pages_say_what_produced_them_and_tables_are_html(site, browser):
    root, _ = site
    view = browser.new_page()
    view.goto(urljoin(root, "notebooks/06_table1.html"))
    text = view.inner_text("article")
    assert "profile smoke" in text and "seed 0" in text and "code revision" in text
    assert view.locator("article table").count() >= 3  # Table 1 and the claims, as HTML
    assert "it/s" not in text and "HBox" not in text  # no progress-bar residue
    view.goto(urljoin(root, "index.html"))  # the docs' index: follow it to a results page
    assert "How-to guides" in view.inner_text("article")
    view.click("article a[href$='results.html']")
    view.wait_for_load_state("load")
    assert view.url.endswith("results.html") and view.locator("article table").count() >= 2
    drawn = view.eval_on_selector_all("article img", "xs => xs.filter(i => i.complete && "
                                      "i.naturalWidth > 0).length")
    assert drawn >= 3  # Figure 2's three heat maps
    view.close()


def test_an_unrun_profile_is_one_clear_error(monkeypatch, tmp_path):
    sandbox = Project(root=tmp_path, params=CHECKOUT.params)  # no results in it
    with pytest.raises(PipelineError, match="has not been run in this checkout.*"
                       "make reproduce PROFILE=quick"):
        book.build("quick", tmp_path / "out", project=sandbox)
