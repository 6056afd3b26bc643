"""The explorer's times as a reader sees them, in Chromium: opening it and answering clicks.

    python benchmarks/explorer.py [--repeats 3] [--screenshot figures/explorer.png]

For each of JupyterLab (run all cells of ``notebooks/explore.ipynb`` on the committed
paper results on a new kernel, from the command to an idle kernel; and the explorer cell
alone, as JupyterLab recorded it) and Voilà (from the page request to the explorer shown), then
each interaction of ``sigqd_utils.presentation.browser.exercise_explorer`` (click a heat-map cell,
choose an agent in the list, click a CVT-Sig descriptor: from the click until the page
shows the answer, the rollout figure redrawn), ``--repeats`` times: min, median, max.
Writes ``benchmarks/results/explorer.json`` and ``.md``; ``--screenshot`` saves the
JupyterLab page after the clicks (the README's picture).
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from sigqd_utils.evaluation.robustness import load_return_grids
from sigqd_utils.plumbing import layout
from sigqd_utils.plumbing.provenance import ROOT, machine_kind, write_json, write_text
from sigqd_utils.presentation import browser

OUT = ROOT / "benchmarks" / "results" / "explorer"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--screenshot", type=Path, help="save the JupyterLab page here (PNG)")
    args = ap.parse_args()
    grid = load_return_grids(layout.profile_dir("paper") / layout.RETURN_GRIDS)[1]
    times: dict[str, list[float]] = {}
    what: dict[str, str] = {}

    def add(name, label, seconds):
        what[name] = label
        times.setdefault(name, []).append(seconds)

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp) / "notebooks"
        root.mkdir()
        shutil.copy(browser.NOTEBOOKS / "explore.ipynb", root / "explore.ipynb")
        log = Path(tmp) / "server.log"
        with browser.jupyterlab(root, log) as (base, token):
            for r in range(args.repeats):
                browser.stop_kernels(base, token)  # each run on a new kernel
                with browser.chromium() as page:
                    add("lab_open", "JupyterLab: run all cells (new kernel)",
                        browser.run_all_cells(page, base, token, "explore.ipynb"))
                    add("lab_explorer_cell", "JupyterLab: the explorer cell",
                        max(browser.cell_seconds(root / "explore.ipynb")))
                    for name, facts in browser.exercise_explorer(page, grid).items():
                        add(f"lab_{name}", f"JupyterLab: {facts['what']}", facts["seconds"])
                    if args.screenshot and r == args.repeats - 1:
                        page.locator(".sigqd-heatmap").first.scroll_into_view_if_needed()
                        page.screenshot(path=str(args.screenshot))
        with browser.voila(root / "explore.ipynb", log) as url:
            for _ in range(args.repeats):
                with browser.chromium() as page:
                    t0 = time.perf_counter()
                    page.goto(url, timeout=120_000)
                    page.wait_for_function(
                        "() => { const e = document.querySelector('.sigqd-agent');"
                        " return e && e.innerText.length; }", timeout=120_000)
                    add("voila_open", "Voilà: open the app", time.perf_counter() - t0)
                    for name, facts in browser.exercise_explorer(page, grid).items():
                        add(f"voila_{name}", f"Voilà: {facts['what']}", facts["seconds"])
    rows = {k: dict(what=what[k], min=min(v), median=statistics.median(v), max=max(v),
                    runs=len(v)) for k, v in times.items()}
    machine = f"{machine_kind()}, {os.cpu_count()} cores"
    write_json(OUT.with_suffix(".json"), dict(rows=rows, machine=machine,
                                              command="python benchmarks/explorer.py"))
    lines = ["| what (seconds) | min | median | max |", "|---|---:|---:|---:|"]
    lines += [f"| {v['what']} | {v['min']:.2f} | {v['median']:.2f} | {v['max']:.2f} |"
              for v in rows.values()]
    lines += ["", f"{args.repeats} runs each on {machine} (`python benchmarks/explorer.py`); "
              f"a click's time runs until the page shows the answer and the rollout figure "
              f"is redrawn."]
    write_text(OUT.with_suffix(".md"), "\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
