"""JupyterLab and Voilà in a real browser: serve them, open notebooks, run them, click.

Used by the browser tests (``tests/browser/``), by ``benchmarks/explorer.py`` (the
explorer's times as a reader sees them) and for the README's screenshot. The
browser is Debian's Chromium (``apt-get install chromium``) driven by Playwright
for Python; nothing is downloaded. A server runs on a free loopback port with
the project's kernel, in a subprocess that is stopped on exit.
"""

from __future__ import annotations

import contextlib
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.error import URLError
from urllib.request import urlopen

from sigqd_utils.plumbing.provenance import ROOT

CHROMIUM = "/usr/bin/chromium"
BIN = Path(sys.executable).parent  # the venv's jupyter and voila
NOTEBOOKS = ROOT / "notebooks"


class BrowserError(Exception):
    """A message for the user (no Chromium, a server that does not start)."""


def require_chromium() -> str:
    if not Path(CHROMIUM).exists():
        raise BrowserError(f"no Chromium at {CHROMIUM}: apt-get install chromium "
                           f"(make e2e installs it)")
    return CHROMIUM


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_up(url: str, proc: subprocess.Popen, log: Path, timeout: float = 60):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            raise BrowserError(f"the server stopped (exit {proc.returncode}); its log: {log}")
        try:
            with urlopen(url, timeout=2):
                return
        except (URLError, ConnectionError, TimeoutError):
            time.sleep(0.25)
    raise BrowserError(f"no answer from {url} within {timeout:.0f} s; the server's log: {log}")


@contextlib.contextmanager
def _serve(cmd: list[str], ready: str, log: Path, env=None):
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env)
    try:
        _wait_up(ready, proc, log)
        yield
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()


# JupyterLab settings of the test server: record each cell's execution times in the
# notebook, no news pop-up over the page
# windowingMode "none": JupyterLab's default windowing skips rendering cells out of view,
# whose text then reads empty (a watched answer far down the explorer never "changes")
LAB_SETTINGS = {
    "@jupyterlab/notebook-extension/tracker.jupyterlab-settings": {"recordTiming": True,
                                                                   "windowingMode": "none"},
    "@jupyterlab/apputils-extension/notification.jupyterlab-settings": {"fetchNews": "false"},
}


@contextlib.contextmanager
def jupyterlab(root_dir: Path, log: Path):
    """A JupyterLab server on ``root_dir`` (its settings and workspaces in
    ``root_dir/.lab``) -> (base url, token); ``window.jupyterapp`` is exposed so that a
    test can run commands (run all cells, save)."""
    import json
    import os
    settings = Path(root_dir) / ".lab" / "settings"
    for name, values in LAB_SETTINGS.items():
        (settings / name).parent.mkdir(parents=True, exist_ok=True)
        (settings / name).write_text(json.dumps(values))
    env = dict(os.environ, JUPYTERLAB_SETTINGS_DIR=str(settings),
               JUPYTERLAB_WORKSPACES_DIR=str(Path(root_dir) / ".lab" / "workspaces"))
    port, token = free_port(), secrets.token_hex(16)
    cmd = [str(BIN / "jupyter"), "lab", "--no-browser", f"--ServerApp.port={port}",
           "--ServerApp.ip=127.0.0.1", f"--IdentityProvider.token={token}",
           f"--ServerApp.root_dir={root_dir}", "--LabApp.expose_app_in_browser=True",
           "--LabApp.news_url=None", "--LabApp.check_for_updates_class="
           "jupyterlab.handlers.announcements.NeverCheckForUpdate", "--allow-root"]
    base = f"http://127.0.0.1:{port}"
    with _serve(cmd, f"{base}/api/status?token={token}", log, env):
        yield base, token


def stop_kernels(base: str, token: str) -> int:
    """Shut down every kernel session of a JupyterLab server (the next run starts cold)
    -> how many."""
    import json
    from urllib.request import Request
    auth = {"Authorization": f"token {token}"}
    with urlopen(Request(f"{base}/api/sessions", headers=auth)) as r:
        sessions = json.load(r)
    for session in sessions:
        urlopen(Request(f"{base}/api/sessions/{session['id']}", method="DELETE", headers=auth))
    return len(sessions)


@contextlib.contextmanager
def voila(notebook: Path, log: Path):
    """The notebook served by Voilà as a page of its own -> its url."""
    port = free_port()
    cmd = [str(BIN / "voila"), str(notebook), "--no-browser", f"--port={port}",
           "--Voila.ip=127.0.0.1", "--theme=light", "--show_tracebacks=True"]
    url = f"http://127.0.0.1:{port}/"
    with _serve(cmd, url, log):
        yield url


@contextlib.contextmanager
def chromium(width: int = 1400, height: int = 1000):
    """A Playwright page in headless Chromium."""
    from playwright.sync_api import sync_playwright
    require_chromium()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            yield browser.new_page(viewport={"width": width, "height": height})
        finally:
            browser.close()


# the notebook panel of JupyterLab's main area showing file ``path``
_PANEL = """const panel = p => Array.from(window.jupyterapp.shell.widgets('main'))
    .find(w => w.context && w.context.path === p && w.sessionContext);"""


def run_all_cells(page, base: str, token: str, path: str, timeout: float = 180) -> float:
    """Open notebook ``path`` in JupyterLab (a fresh workspace), run all its cells, wait
    until every cell has run and its kernel is idle, save it -> seconds from run to idle."""
    page.goto(f"{base}/lab/tree/{path}?reset&token={token}")
    page.wait_for_function(f"""p => {{ {_PANEL}
        const nb = window.jupyterapp && panel(p);
        const kernel = nb && nb.sessionContext.session && nb.sessionContext.session.kernel;
        return kernel && kernel.connectionStatus === 'connected'; }}""", arg=path,
                           timeout=timeout * 1000)
    t0 = time.perf_counter()
    page.evaluate(f"""p => {{ {_PANEL}
        window.jupyterapp.shell.activateById(panel(p).id);
        return window.jupyterapp.commands.execute('notebook:run-all-cells'); }}""", path)
    page.wait_for_function(f"""p => {{ {_PANEL}
        const nb = panel(p), cells = Array.from(nb.content.model.cells);
        const ran = cells.every(c => c.type !== 'code' || c.executionCount !== null);
        return ran && nb.sessionContext.session.kernel.status === 'idle'; }}""", arg=path,
                           timeout=timeout * 1000, polling=250)
    seconds = time.perf_counter() - t0
    page.evaluate(f"p => {{ {_PANEL} return panel(p).context.save(); }}", path)
    return seconds


def cell_seconds(notebook: Path) -> list[float]:
    """Each code cell's execution seconds as JupyterLab recorded them (``recordTiming``)."""
    import json
    from datetime import datetime
    out = []
    for c in json.loads(Path(notebook).read_text())["cells"]:
        t = c.get("metadata", {}).get("execution", {})
        if c["cell_type"] == "code" and "shell.execute_reply" in t:
            start = t.get("iopub.execute_input") or t["shell.execute_reply.started"]
            out.append((datetime.fromisoformat(t["shell.execute_reply"].replace("Z", "+00:00"))
                        - datetime.fromisoformat(start.replace("Z", "+00:00"))).total_seconds())
    return out


def errors(notebook: Path) -> list[str]:
    """The error outputs of a saved notebook: 'ename: evalue' each."""
    import json
    cells = json.loads(Path(notebook).read_text())["cells"]
    return [f"{o['ename']}: {o['evalue']}" for c in cells for o in c.get("outputs", [])
            if o.get("output_type") == "error"]


def canvases(page, selector: str = ".jupyter-matplotlib-canvas-div canvas") -> list[dict]:
    """Every ipympl figure drawn in the page: its size and whether it shows more than one
    colour (a drawn figure, not an empty canvas)."""
    return page.eval_on_selector_all(selector, """xs => xs.map(c => {
        const w = c.width, h = c.height;
        let colours = 0;
        if (w && h) {
            const d = c.getContext('2d').getImageData(0, 0, w, h).data, seen = new Set();
            for (let i = 0; i < d.length && seen.size < 3; i += 4 * 97)
                seen.add(d[i] * 65536 + d[i + 1] * 256 + d[i + 2]);
            colours = seen.size;
        }
        return {width: w, height: h, drawn: colours > 1};
    })""")


def drawn_canvases(page, at_least: int, timeout: float = 60) -> list[dict]:
    """``canvases`` once at least ``at_least`` are drawn: each figure is scrolled into view
    in turn (JupyterLab renders outputs lazily, out of view they may not be drawn yet)."""
    t0 = time.perf_counter()
    while True:
        figures = page.locator(".jupyter-matplotlib-canvas-div")
        for i in range(figures.count()):
            figures.nth(i).scroll_into_view_if_needed()
        drawn = [c for c in canvases(page) if c["drawn"]]
        if len(drawn) >= at_least or time.perf_counter() - t0 > timeout:
            return drawn
        time.sleep(0.5)


def click_figure(page, css_class: str, fx: float, fy: float):
    """Click the ipympl figure of widget class ``css_class`` at fractions (fx, fy) of its
    width and height from its top-left corner, once it has stopped moving (JupyterLab lays
    out the outputs around it as it scrolls)."""
    target = page.locator(f".{css_class} .jupyter-matplotlib-canvas-div").first
    target.scroll_into_view_if_needed()
    box, t0 = target.bounding_box(), time.perf_counter()
    while time.perf_counter() - t0 < 5:
        page.wait_for_timeout(150)
        again = target.bounding_box()
        if again == box:
            break
        box = again
    page.mouse.click(box["x"] + fx * box["width"], box["y"] + fy * box["height"])


def _until_sized(page, selector: str, timeout: float = 30):
    """Wait until the first canvas under ``selector`` has a size (ipympl sizes it after the
    page shows it; an unsized canvas has no pixels to fingerprint)."""
    page.wait_for_function("s => { const c = document.querySelector(s + ' canvas');"
                           " return c && c.width > 0 && c.height > 0; }", arg=selector,
                           timeout=timeout * 1000, polling="raf")


def fingerprint(page, selector: str) -> int:
    """A hash of the first canvas under ``selector`` (changes when the figure is redrawn)."""
    return page.eval_on_selector(f"{selector} canvas", """c => {
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        let h = 0;
        for (let i = 0; i < d.length; i += 4 * 13) h = (h * 31 + d[i] + d[i + 1] + d[i + 2]) | 0;
        return h;
    }""")


def _until_changed(page, texts: dict, timeout: float = 30):
    """Wait until every selector of ``texts`` shows another text than the one given."""
    for selector, text in texts.items():
        page.wait_for_function("([s, b]) => { const e = document.querySelector(s);"
                               " return e && e.innerText !== b; }", arg=[selector, text],
                               timeout=timeout * 1000, polling="raf")


def exercise_explorer(page, grid, shots: Path | None = None) -> dict:
    """What a reader does in the explorer, in an open page (JupyterLab or Voilà) ->
    {action: {"what", "seconds": until the page shows the answer, "before", "after": the
    watched texts}} for the actions ``click_cell`` (a heat-map cell), ``choose_agent``
    (another agent in the list), ``click_pca`` (a point of CVT-Sig's PCA), ``choose_team``
    (a team of one in the team view) and, when return grids of another environment have
    results, ``choose_environment`` (the environment menu's second entry)."""
    from sigqd_utils.presentation.explore import cell_position
    page.wait_for_selector(".sigqd-agent", state="attached")
    page.wait_for_function("() => document.querySelector('.sigqd-agent').innerText.length")
    out = {}

    def act(name, what, action, watched, canvas=".sigqd-rollout", timeout=30):
        texts = {s: page.inner_text(s) for s in watched}
        if canvas:
            _until_sized(page, canvas, timeout)
        painted = fingerprint(page, canvas) if canvas else None
        action()
        t0 = time.perf_counter()
        _until_changed(page, texts, timeout)
        while canvas and fingerprint(page, canvas) == painted:
            if time.perf_counter() - t0 > timeout:
                raise BrowserError(f"{canvas} was not redrawn within {timeout} s of '{what}'")
            time.sleep(0.01)
        out[name] = dict(what=what, seconds=time.perf_counter() - t0, before=texts,
                         after={s: page.inner_text(s) for s in watched})
        if shots is not None:
            shots.mkdir(parents=True, exist_ok=True)
            page.screenshot(path=str(shots / f"{name}.png"))

    act("click_cell", "click a heat-map cell",
        lambda: click_figure(page, "sigqd-heatmap", *cell_position(grid, 1, 1)),
        [".sigqd-cell", ".sigqd-agent", ".sigqd-agents"])
    act("choose_agent", "choose an agent in the list",
        lambda: page.locator(".sigqd-agents select").select_option(index=1),
        [".sigqd-agent"])
    act("click_pca", "click a CVT-Sig descriptor",
        lambda: click_figure(page, "sigqd-pca", 0.3, 0.8), [".sigqd-agent"])
    act("choose_team", "choose a team size",
        lambda: page.locator(".sigqd-team-size select").select_option(index=0),
        [".sigqd-team-text"], canvas=".sigqd-team")
    if page.locator(".sigqd-env select option").count() > 1:
        act("choose_environment", "choose another environment",
            lambda: page.locator(".sigqd-env select").select_option(index=1),
            [".sigqd-status", ".sigqd-agent"], timeout=180)  # a first visit compiles the
        # environment's engine (numba, 20-40 s on 2 busy cores; cached after)
    return out
