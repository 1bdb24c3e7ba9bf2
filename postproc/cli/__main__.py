"""``python -m postproc.cli``: the ``hexapod`` command."""

import sys

from .main import main

sys.exit(main())
