"""``python -m sigqd_utils COMMAND ...``: the ``sigqd`` command (``workflow.cli``)."""

import sys

from sigqd_utils.workflow.cli import main

sys.exit(main())
