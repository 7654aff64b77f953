"""``python -m fmdp`` is the ``fmdp`` command."""

import sys

from fmdp.cli.main import main

sys.exit(main())
