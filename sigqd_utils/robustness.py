"""``python -m sigqd_utils.robustness``, kept for old scripts: the command ``sigqd robustness``."""

import sys

if __name__ == "__main__":
    from sigqd_utils.workflow.cli import main
    sys.exit(main(["robustness", *sys.argv[1:]]))
