"""``python -m frfdecouple.cli``: the command-line interface (as ``python -m frfdecouple``)."""

import sys

from . import main

sys.exit(main())
