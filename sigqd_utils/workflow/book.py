"""The reproduction as a static site: the documentation pages and a profile's executed notebooks.

    sigqd book [--profile paper] [--out build/book/paper]
                               [--screenshot figures/book_page.png]

Sphinx with MyST-NB (``book/conf.py``) renders the notebooks exactly as the
pipeline executed them into ``data/<profile>/executed/`` (nothing runs at
build time), each page headed by the profile, seed and code revision that made
it (from the step's stamp), with progress-bar widgets and stderr left out of the
page (not out of the record). The front page is ``docs/index.md``; every page of
``docs/`` and the project's BENCHMARKS.md, CONTRIBUTING.md and CHANGELOG.md are pages of
the site, their images copied in, links between them kept, links to other files of the
checkout shown as their paths. Sphinx runs with ``-W``: a broken cross-reference or a
missing figure fails the build.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import sys
from pathlib import Path

from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import ROOT, read_json, write_text
from sigqd_utils.presentation.browser import CHROMIUM
from sigqd_utils.workflow.steps import CHECKOUT, PipelineError, Project

CONFIG = ROOT / "book"  # conf.py
BUILD = ROOT / "build" / "book"
DOCS = ROOT / "docs"
ROOT_PAGES = ("BENCHMARKS.md", "CONTRIBUTING.md", "CHANGELOG.md")  # beside docs/ in the site
LINK = re.compile(r"(?<!!)\[([^\]]*)\]\(([^)\s]+)\)")
WIDGET = "application/vnd.jupyter.widget-view+json"  # tqdm's notebook bars
IMAGE = re.compile(r"!\[([^\]]*)\]\(([^)\s]+\.(?:png|svg|jpg))\)")


def executed(profile: str, project: Project = CHECKOUT) -> dict[str, Path]:
    """{step: executed notebook} of the steps ``profile`` runs, or one error naming what to
    run."""
    cfg = project.load_profile(profile)
    data_dir, _ = project.dirs_for(profile, cfg)
    found = {s.name: data_dir / layout.EXECUTED / f"{s.name}.ipynb"
             for s in project.profile_steps(cfg)}
    missing = [n for n, p in found.items() if not p.exists()]
    if missing:
        raise PipelineError(f"profile {profile!r} has not been run in this checkout "
                            f"({data_dir / layout.EXECUTED} lacks {', '.join(missing)}): run "
                            f"`make reproduce PROFILE={profile}` first")
    return found


def page(notebook: dict, stamp: dict | None, profile: str, step: str) -> dict:
    """A copy of an executed notebook for the site: widget outputs dropped, a first cell
    saying which profile, seed and code revision produced it."""
    nb = json.loads(json.dumps(notebook))
    for cell in nb["cells"]:
        if cell["cell_type"] == "code":
            cell["outputs"] = [o for o in cell.get("outputs", [])
                               if WIDGET not in o.get("data", {})]
    stamp = stamp or {}
    seed = (stamp.get("parameters") or {}).get("seed", "?")
    note = (f"*Executed by the pipeline: profile `{profile}`, step `{step}`, seed {seed}, code "
            f"revision `{short(stamp.get('git_revision'))}`, finished "
            f"{stamp.get('finished', '?')} in {stamp.get('seconds', float('nan')):.0f} s on "
            f"{stamp.get('cpu', 'an unknown CPU')}.*")
    nb["cells"].insert(0, {"cell_type": "markdown", "metadata": {}, "source": note,
                           **({"id": "sigqd-provenance"} if nb.get("nbformat_minor", 0) >= 5
                              else {})})
    return nb


def short(revision: str | None) -> str:
    """A git revision as people quote it: 12 hex digits, "-dirty" kept."""
    if not revision:
        return "unknown"
    return revision[:12] + ("-dirty" if revision.endswith("-dirty") else "")


def copy_images(markdown: str, src: Path, base: Path) -> str:
    """Copy the images a Markdown text shows (paths relative to ``base``, the page's folder
    in the checkout) into ``src/images`` and point the text at the copies."""
    def copy(m):
        image = (base / m[2]).resolve()
        if not image.exists():
            raise PipelineError(f"{m[2]} (shown by a page in {base}) is missing: run the step "
                                f"that draws it")
        target = src / "images" / str(image.relative_to(ROOT)).replace("/", "_")
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(image, target)
        return f"![{m[1]}](images/{target.name})"
    return IMAGE.sub(copy, markdown)


def site_links(markdown: str, base: Path, pages: dict[Path, str]) -> str:
    """Links of a page (relative to ``base``): to another page of the site, that page's name
    (its anchor kept); to anything else of the checkout, its path as code; the web as is."""
    def link(m):
        target, _, anchor = m[2].partition("#")
        if not target or re.match(r"[a-z]+:", target):
            return m[0]
        path = (base / target).resolve()
        if path in pages:
            return f"[{m[1]}]({pages[path]}{'#' + anchor if anchor else ''})"
        return f"{m[1]} (`{path.relative_to(ROOT) if path.is_relative_to(ROOT) else target}`)"
    return LINK.sub(link, markdown)


def sources(profile: str, src: Path, project: Project = CHECKOUT) -> list[str]:
    """Write the site's pages into ``src``; returns the notebook pages' names."""
    notebooks = executed(profile, project)
    if src.exists():
        shutil.rmtree(src)
    (src / "notebooks").mkdir(parents=True)
    data_dir, _ = project.dirs_for(profile, project.load_profile(profile))
    revisions = []
    for step, path in notebooks.items():
        stamp = read_json(data_dir / layout.step_record(step))
        revisions.append((stamp or {}).get("git_revision"))
        nb = page(json.loads(path.read_text()), stamp, profile, step)
        write_text(src / "notebooks" / f"{step}.ipynb", json.dumps(nb))
    docs = sorted(DOCS.glob("*.md"))
    pages = {p.resolve(): p.name for p in docs}
    pages.update({(ROOT / name).resolve(): name for name in ROOT_PAGES})
    for path, name in pages.items():
        text = copy_images(site_links(path.read_text(), path.parent, pages), src, path.parent)
        if name == "index.md":
            text += index_toc(profile, notebooks, [n for n in pages.values() if n != name],
                              project, next(iter(revisions), None))
        write_text(src / name, text)
    return list(notebooks)


def index_toc(profile: str, notebooks: dict, pages: list[str], project: Project,
              revision: str | None = None) -> str:
    """The front page's tables of contents: the documentation pages, then the profile's
    executed notebooks (made at code ``revision``, its first step's), and which steps the
    profile does not run."""
    left = [s.name for s in project.steps if s.name not in notebooks]
    toc = "\n".join(p.removesuffix(".md") for p in pages)
    nbs = "\n".join(f"notebooks/{s}" for s in notebooks)
    return (f"\n## The site\n\n"
            f"The pages above, and the notebooks of profile `{profile}` as the pipeline "
            f"executed them (code revision `{short(revision)}`); nothing is executed to build "
            f"it (`make book`)."
            + (f" This profile does not run {', '.join(left)}: those notebooks are not here."
               if left else "")
            + f"\n\n```{{toctree}}\n:maxdepth: 1\n:caption: Documentation\n\n{toc}\n```\n\n"
            f"```{{toctree}}\n:maxdepth: 1\n:caption: The notebooks\n\n{nbs}\n```\n")


def build(profile: str = "paper", out: Path | None = None, project: Project = CHECKOUT) -> Path:
    """Build the site of ``profile`` into ``out`` (default build/book/<profile>) from the
    executed notebooks of ``project`` (the checkout); returns the front page's path."""
    from sphinx.cmd.build import build_main
    out = Path(out or BUILD / profile)
    src = out.parent / f"{out.name}_src"
    sources(profile, src, project)
    code = build_main(["-b", "html", "-q", "-W", "--keep-going", "-c", str(CONFIG), str(src),
                       str(out)])
    if code:
        raise PipelineError(f"sphinx-build failed (exit {code}) on {src}")
    return out / "index.html"


def screenshot(html: Path, png: Path, width: int = 1280, height: int = 900) -> Path:
    """A PNG of a built page in headless Chromium (Debian's, driven by Playwright)."""
    from playwright.sync_api import sync_playwright
    if not Path(CHROMIUM).exists():
        raise PipelineError(f"no Chromium at {CHROMIUM}: apt-get install chromium")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        view = browser.new_page(viewport={"width": width, "height": height})
        view.goto(Path(html).resolve().as_uri())
        png.parent.mkdir(parents=True, exist_ok=True)
        view.screenshot(path=str(png))
        browser.close()
    return png


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="sigqd book",
                                 description=__doc__.splitlines()[0])
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--out", help="where the site goes (default build/book/<profile>)")
    ap.add_argument("--screenshot", help="also save a PNG of this page of the site "
                    "(e.g. notebooks/05_robustness.html) at --screenshot-to")
    ap.add_argument("--screenshot-to", default=str(ROOT / "figures" / "book_page.png"))
    args = ap.parse_args(argv)
    try:
        index = build(args.profile, args.out)
        print(f"site of profile {args.profile}: {index}")
        if args.screenshot:
            print("screenshot:", screenshot(index.parent / args.screenshot,
                                             Path(args.screenshot_to)))
    except PipelineError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
