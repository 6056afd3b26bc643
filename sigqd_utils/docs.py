"""Keep the README's generated blocks equal to the files they come from.

    python -m sigqd_utils.docs [--check]

A block in a Markdown file is written as

    <!-- from: data/paper/seeds/summary.md -->
    ... the file's text, its first heading dropped, the others two levels deeper ...
    <!-- end -->

``python -m sigqd_utils.docs`` rewrites every block of README.md from its
file; ``--check`` only says which blocks are stale (exit 1), as the tests do.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from .provenance import ROOT, atomic_write

BLOCK = re.compile(r"(<!-- from: (?P<src>[^ ]+) -->\n)(?P<body>.*?)(<!-- end -->)", re.S)


def block_text(src: Path, demote: int = 2) -> str:
    """A generated file's text as the README shows it: without its first # heading, the
    other headings ``demote`` levels deeper (## -> ####), so they nest under the README's."""
    if not src.exists():
        raise ValueError(f"{src} is missing: run the step that writes it (make reproduce)")
    lines = src.read_text().strip("\n").splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    lines = ["#" * demote + line if line.startswith("#") else line for line in lines]
    return "\n".join(lines).strip("\n") + "\n"


def render(text: str, root: Path = ROOT) -> tuple[str, list[str]]:
    """``text`` with every block refilled from its file, and the sources that changed."""
    stale = []

    def fill(m):
        body = block_text(root / m["src"])
        if body != m["body"]:
            stale.append(m["src"])
        return m[1] + body + m[4]
    return BLOCK.sub(fill, text), stale


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sigqd_utils.docs", description=__doc__.split(
        "\n")[0])
    ap.add_argument("--check", action="store_true", help="only report stale blocks")
    ap.add_argument("--file", default=str(ROOT / "README.md"))
    args = ap.parse_args(argv)
    path = Path(args.file)
    try:
        new, stale = render(path.read_text())
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.check:
        for src in stale:
            print(f"{path.name}: the block from {src} is stale: run python -m sigqd_utils.docs")
        return 1 if stale else 0
    if stale:
        atomic_write(path, lambda tmp: Path(tmp).write_text(new))
    print(f"{path.name}: {len(stale)} block(s) rewritten ({', '.join(stale) or 'none stale'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
