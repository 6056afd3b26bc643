"""The ``sigqd`` command: one entry point, a subcommand per task.

    sigqd reproduce [--profile quick] [--only STEP] [--force] [--status] [--scheduler ADDR]
    sigqd verify [--profile quick]
    sigqd robustness MODEL [--grid 20x20] [--rollouts 10] [--against PROFILE] [--out DIR]
    sigqd book [--profile paper]
    sigqd docs [--check]

``python -m sigqd_utils`` is the same command. Each subcommand's ``--help`` lists its
options; its module's ``main`` does the work.
"""

from __future__ import annotations

import sys


def _reproduce(argv):
    from sigqd_utils.workflow import pipeline
    return pipeline.main(argv)


def _verify(argv):
    from sigqd_utils.workflow import verify
    return verify.main(argv)


def _robustness(argv):
    from sigqd_utils.presentation import challenge
    return challenge.main(argv)


def _book(argv):
    from sigqd_utils.workflow import book
    return book.main(argv)


def _docs(argv):
    from sigqd_utils.presentation import docs
    return docs.main(argv)


COMMANDS = {
    "reproduce": (_reproduce, "run a profile's notebooks in order, then the verdict against git"),
    "verify": (_verify, "compare a profile's result files with the committed ones"),
    "robustness": (_robustness, "put your own agent (SB3 zip or parameters) through the challenge"),
    "book": (_book, "build the site of a profile's executed notebooks"),
    "docs": (_docs, "refill README.md, BENCHMARKS.md and docs/ from the result files"),
}


def usage() -> str:
    width = max(map(len, COMMANDS))
    lines = [f"  {name:{width}s}  {text}" for name, (_, text) in COMMANDS.items()]
    return "usage: sigqd COMMAND [options]   (sigqd COMMAND --help)\n\ncommands:\n" + \
        "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"error: unknown command {command!r}; one of {', '.join(COMMANDS)}\n\n{usage()}",
              file=sys.stderr)
        return 2
    return COMMANDS[command][0](rest)


if __name__ == "__main__":
    sys.exit(main())
