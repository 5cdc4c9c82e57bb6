"""``python -m drlr.bench --worker <spec>``: drlr's loop under the bench (:mod:`drlr.bench.worker`)."""

import sys

from drlr.bench.worker import main

sys.exit(main())
