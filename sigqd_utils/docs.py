"""``python -m sigqd_utils.docs``, kept for old scripts: the command ``sigqd docs``."""

import sys

if __name__ == "__main__":
    from sigqd_utils.workflow.cli import main
    sys.exit(main(["docs", *sys.argv[1:]]))
