"""``python -m linegraph``: the ``linegraph`` command (:func:`linegraph.apps.cli.main`)."""

import sys

from linegraph.apps.cli import main

sys.exit(main())
