"""``python -m fmdp`` is the ``fmdp`` command."""

import sys

from .cli import main

sys.exit(main())
