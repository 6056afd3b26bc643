"""``python -m sigqd_utils.verify``, kept for old scripts: the command ``sigqd verify``."""

import sys

if __name__ == "__main__":
    from sigqd_utils.workflow.cli import main
    sys.exit(main(["verify", *sys.argv[1:]]))
