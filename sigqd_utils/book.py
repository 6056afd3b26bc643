"""``python -m sigqd_utils.book``, kept for old scripts: the command ``sigqd book``."""

import sys

if __name__ == "__main__":
    from sigqd_utils.workflow.cli import main
    sys.exit(main(["book", *sys.argv[1:]]))
