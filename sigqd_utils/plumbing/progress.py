"""Progress bars that the pipeline can watch from outside the notebook's kernel.

``bar(...)`` is ``tqdm.auto.tqdm``; when the environment names a progress file
(``SIGQD_PROGRESS``, set by the pipeline for the kernels it starts), every
refresh of the bar also replaces that file's one line with the bar's text
("RL-All 17/48 [05:12<09:40, PPO seed 5: solved at 30720 steps]"), which the
pipeline prints beside its step counter. A notebook run by hand is unaffected.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

from tqdm.auto import tqdm

PROGRESS_ENV = "SIGQD_PROGRESS"
INTERVAL = 0.5  # seconds between two writes of the progress file


class Reporting(tqdm):
    """A ``tqdm.auto`` bar whose every refresh also goes to the progress file."""

    _last = 0.0

    def display(self, *args, **kwargs):
        shown = super().display(*args, **kwargs)
        now = time.monotonic()
        if now - self._last >= INTERVAL or self.n == self.total:
            self._last = now
            report(self.format_meter(**self.format_dict))
        return shown


def report(line: str) -> None:
    """Replace the progress file's line (no-op without ``SIGQD_PROGRESS``)."""
    path = os.environ.get(PROGRESS_ENV)
    if not path:
        return
    tmp = f"{path}.{os.getpid()}.tmp"
    try:
        Path(tmp).write_text(line.replace("\r", "").strip() + "\n")
        os.replace(tmp, path)
    except OSError:
        pass  # progress is a courtesy: never fail a step for it


def bar(*args, **kwargs):
    """A tqdm bar (``tqdm.auto``) that also reports to the pipeline when it watches."""
    if not os.environ.get(PROGRESS_ENV) or kwargs.get("disable"):
        return tqdm(*args, **kwargs)
    return Reporting(*args, **kwargs)


def grow(bar, n: int) -> None:
    """Add n to a bar's total (work found on the way), to the notebook widget's too."""
    bar.total += n
    container = getattr(bar, "container", None)
    if container is not None:  # tqdm.notebook: (label, IntProgress, text)
        container.children[1].max = bar.total
    bar.refresh()


def read(path) -> str:
    """The last reported line of a progress file ('' if none yet)."""
    try:
        return Path(path).read_text().strip()
    except OSError:
        return ""
