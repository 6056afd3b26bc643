"""``python -m sigqd_utils.pipeline``, kept for old scripts: the command ``sigqd reproduce``."""

import sys

if __name__ == "__main__":
    from sigqd_utils.workflow.cli import main
    sys.exit(main(["reproduce", *sys.argv[1:]]))
