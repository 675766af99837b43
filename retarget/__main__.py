"""``python -m retarget`` is the same as the ``retarget`` console script."""

import sys

from retarget.cli import main

sys.exit(main())
