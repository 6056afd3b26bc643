"""Keep the numbers and tables of README.md, BENCHMARKS.md and docs/ pages (``FILES``) equal
to the files they come from.

    sigqd docs [--check]

A block in a Markdown file is written as

    <!-- from: data/paper/seeds/summary.md -->
    ... the file's text, its first heading dropped, the others two levels deeper ...
    <!-- end -->

and one number inside a sentence as

    <!-- from: data/paper/table1.csv#RL-All.robustness_score -->183,962<!-- end -->

(a CSV's row, named by its first column or as ``@<index>``, and column; or a JSON
file's dotted key). Three blocks come from the package itself (``PACKAGE_BLOCKS``):
``<!-- from: sigqd_utils#modules -->`` its module table (each module with the first sentence
of its docstring), ``#api`` the public names with their signatures and docstrings, ``#cli``
every ``sigqd`` subcommand's ``--help``. ``sigqd docs`` rewrites every block and number from
its file;
``--check`` only says which are stale (exit 1), as the tests do.
"""

from __future__ import annotations

import argparse
import csv
import json
import re
import sys
import textwrap
from pathlib import Path

from sigqd_utils.plumbing.provenance import ROOT, write_text

BLOCK = re.compile(r"(<!-- from: (?P<src>[^ #]+)(?:#(?P<key>[^ ]+))? -->\n?)(?P<body>.*?)"
                   r"(<!-- end -->)", re.S)
FILES = ("README.md", "BENCHMARKS.md",
         *sorted(str(f.relative_to(ROOT)) for f in (ROOT / "docs").glob("*.md")))


def value_text(src: Path, key: str) -> str:
    """One number of a CSV (``row.column``, the row named by its first column) or a JSON
    file (dotted keys), formatted for reading (``table.number``)."""
    if not src.exists():
        raise ValueError(f"{src} is missing: run the step that writes it (make reproduce)")
    try:
        if src.suffix == ".csv":
            row, column = key.split(".", 1)
            with open(src, newline="") as f:
                records = list(csv.DictReader(f))
            rows = {r[next(iter(r))]: r for r in records}
            value = (records[int(row[1:])] if row.startswith("@") else rows[row])[column]
        else:
            value = json.loads(src.read_text())
            for part in key.split("."):
                value = value[int(part)] if isinstance(value, list) else value[part]
    except (KeyError, IndexError, ValueError) as err:
        raise ValueError(f"{src}#{key}: no such value ({err})") from None
    from sigqd_utils.evaluation.table import number
    try:
        return number(float(value), whole=True)
    except (TypeError, ValueError):
        return str(value)


def first_paragraph(docstring: str | None) -> str:
    """A docstring's first paragraph, on one line."""
    return " ".join((docstring or "").strip().split("\n\n")[0].split())


def first_sentence(docstring: str | None) -> str:
    """A docstring's first sentence, on one line (its first paragraph if it has no full stop)."""
    paragraph = first_paragraph(docstring)
    found = re.search(r"^(.+?[.!?])(?:\s|$)", paragraph)
    return (found[1] if found else paragraph).replace("|", "\\|")


def module_table(package: Path) -> str:
    """Markdown: every module of ``package`` by layer (``plumbing.modules.LAYERS``, top
    first), with the first sentence of its docstring."""
    import ast

    from sigqd_utils.plumbing.modules import LAYERS
    rows = ["| layer | module | what it holds |", "|---|---|---|"]
    for layer in reversed(LAYERS):
        for path in sorted((package / layer).glob("*.py")):
            if path.name != "__init__.py":
                doc = ast.get_docstring(ast.parse(path.read_text()))
                rows.append(f"| `{layer}` | `{path.stem}` | {first_sentence(doc)} |")
    return "\n".join(rows) + "\n"


def public_api(package: Path) -> dict:
    """``sigqd_utils.API`` ({public name: module}) as the package's ``__init__.py`` writes it,
    read from the source (this layer does not import the package's top)."""
    import ast
    tree = ast.parse((package / "__init__.py").read_text())
    for node in tree.body:
        if isinstance(node, ast.Assign) and [t.id for t in node.targets
                                             if isinstance(t, ast.Name)] == ["API"]:
            return ast.literal_eval(node.value)
    raise ValueError(f"{package / '__init__.py'} has no API mapping")


def api_reference(package: Path) -> str:
    """Markdown: every public name (``public_api``), its module, its signature (one
    parameter a line when long) and its docstring's first paragraph, as written."""
    import importlib
    import inspect

    parts = []
    for name, module in sorted(public_api(package).items()):
        obj = getattr(importlib.import_module(module), name)
        parts.append(f"#### `{name}`\n\n`{module}`")
        if callable(obj):
            params = [str(q) for q in inspect.signature(obj).parameters.values()]
            one = f"{name}({', '.join(params)})"
            sig = one if len(one) <= 96 else f"{name}(\n" + "".join(
                f"    {q},\n" for q in params) + ")"
            doc = inspect.getdoc(obj) or ""
            parts.append(f"```python\n{sig}\n```\n\n{wrapped(first_paragraph(doc))}"
                         + "".join(f"\n\n{block}" for block in reference_sections(doc)))
        else:
            parts.append(f"A {type(obj).__name__}: " + ", ".join(f"`{k}`" for k in obj) + ".")
    return "\n\n".join(parts) + "\n"


SECTIONS = ("Args", "Attributes", "Returns")  # Google-style docstring sections (pyribs')


def reference_sections(doc: str) -> list[str]:
    """A docstring's ``Args:`` / ``Attributes:`` / ``Returns:`` sections as Markdown: a bold
    heading, each argument a list item ``name``: its text (continuation lines joined);
    ``Returns`` as one paragraph."""
    blocks, current, items = [], None, []

    def close():
        if current is None:
            return
        if current == "Returns":
            blocks.append(wrapped(f"**Returns**: {' '.join(items)}"))
        else:
            blocks.append(f"**{current}**\n\n" + "\n".join(wrapped(f"- {i}") for i in items))
    for line in doc.splitlines():
        head = line.rstrip().rstrip(":")
        if line.rstrip().endswith(":") and head in SECTIONS and not line.startswith(" "):
            close()
            current, items = head, []
        elif current is None or not line.strip():
            continue
        elif current != "Returns" and re.match(r"^ {4}\S", line) and ":" in line:
            name, text = line.strip().split(":", 1)
            items.append(f"`{name}`: {text.strip()}")
        elif items:
            items[-1] += " " + line.strip()
        else:
            items.append(line.strip())
    close()
    return blocks


def cli_reference(package: Path) -> str:
    """Markdown: the ``sigqd`` command's usage and every subcommand's ``--help``, as
    ``python -m sigqd_utils`` prints them at 100 columns (the same text on every terminal;
    run, not imported: the command is the layer above this one)."""
    import os
    import subprocess

    def run(*args) -> str:
        out = subprocess.run([sys.executable, "-m", package.name, *args], capture_output=True,
                             text=True, cwd=package.parent, timeout=300,
                             env=dict(os.environ, COLUMNS="100"))
        return (out.stdout or out.stderr).strip()
    usage = run("--help")
    commands = re.findall(r"(?m)^  ([a-z]+)  ", usage)
    blocks = [f"```text\n{usage}\n```"]
    blocks += [f"#### `sigqd {name}`\n\n```text\n{run(name, '--help')}\n```"
               for name in commands]
    return "\n\n".join(blocks) + "\n"


PACKAGE_BLOCKS = {"modules": module_table, "api": api_reference, "cli": cli_reference}


def block_text(src: Path, demote: int = 2) -> str:
    """A generated file's text as the README shows it: without its first # heading, the
    other headings ``demote`` levels deeper (## -> ####), so they nest under the README's."""
    if not src.exists():
        raise ValueError(f"{src} is missing: run the step that writes it (make reproduce)")
    lines = src.read_text().strip("\n").splitlines()
    if lines and lines[0].startswith("# "):
        lines = lines[1:]
    lines = ["#" * demote + line if line.startswith("#") else wrapped(line) for line in lines]
    return "\n".join(narrow(lines)).strip("\n") + "\n"


WIDTH = 100  # a generated paragraph's lines, so that the pages read as text
COLUMNS = 8  # a generated table's columns at most, so that it does not scroll sideways


def cells(row: str) -> list[str]:
    return [c.strip() for c in row.strip().strip("|").split("|")]


def table_text(rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0]),
            *("| " + " | ".join(r) + " |" for r in rows[1:])]


def narrow(lines: list[str]) -> list[str]:
    """Every Markdown table of ``lines`` wider than ``COLUMNS``: transposed when it has
    fewer rows than ``COLUMNS`` (Table 1's populations become its columns), else split into
    tables of its first column and ``COLUMNS`` - 1 others; the rest as it is."""
    out, i = [], 0
    while i < len(lines):
        if not (lines[i].startswith("|") and i + 1 < len(lines)
                and re.match(r"^\|(\s*:?-+:?\s*\|)+\s*$", lines[i + 1])):
            out.append(lines[i])
            i += 1
            continue
        j = i + 2
        while j < len(lines) and lines[j].startswith("|"):
            j += 1
        rows = [cells(lines[i])] + [cells(r) for r in lines[i + 2:j]]
        if len(rows[0]) <= COLUMNS:
            out += lines[i:j]
        elif len(rows) <= COLUMNS:
            out += table_text([list(col) for col in zip(*rows)])
        else:
            step = COLUMNS - 1
            for k in range(1, len(rows[0]), step):
                out += table_text([[r[0], *r[k:k + step]] for r in rows]) + [""]
            out.pop()
        i = j
    return out


def wrapped(line: str) -> str:
    """A long line of prose (or a bullet) wrapped at ``WIDTH``, a bullet's continuation
    lines indented under its text; table rows, headings and short lines as they are."""
    if len(line) <= WIDTH or line.startswith(("|", "#", "    ", "```", "<")):
        return line
    bullet = re.match(r"(\s*(?:[-*]|\d+\.)\s+)", line)
    indent = " " * len(bullet[1]) if bullet else ""
    return textwrap.fill(line, WIDTH, subsequent_indent=indent, break_long_words=False,
                         break_on_hyphens=False)


def render(text: str, root: Path = ROOT) -> tuple[str, list[str]]:
    """``text`` with every block refilled from its file, and the sources that changed."""
    stale = []

    def fill(m):
        src = root / m["src"]
        if m["key"] in PACKAGE_BLOCKS and src.is_dir():
            body = PACKAGE_BLOCKS[m["key"]](src)
        else:
            body = value_text(src, m["key"]) if m["key"] else block_text(src)
        if body != m["body"]:
            stale.append(m["src"] + (f"#{m['key']}" if m["key"] else ""))
        return m[1] + body + m[5]
    return BLOCK.sub(fill, text), stale


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="sigqd docs", description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="only report stale blocks")
    ap.add_argument("--file", action="append", help="a Markdown file (default: "
                    + ", ".join(FILES) + ")")
    args = ap.parse_args(argv)
    any_stale = False
    for path in map(Path, args.file or [ROOT / f for f in FILES]):
        try:
            new, stale = render(path.read_text())
        except ValueError as err:
            print(f"error: {path.name}: {err}", file=sys.stderr)
            return 2
        any_stale |= bool(stale)
        if args.check:
            for src in stale:
                print(f"{path.name}: the block from {src} is stale: run make docs")
            continue
        if stale:
            write_text(path, new)
        print(f"{path.name}: {len(stale)} block(s) rewritten ({', '.join(stale) or 'none stale'})")
    return 1 if args.check and any_stale else 0


if __name__ == "__main__":
    sys.exit(main())
