"""``python -m drlr.cli``: the ``drlr`` command."""

import sys

from drlr.cli.main import main

sys.exit(main())
