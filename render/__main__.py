"""``python -m render OUT_DIR``: write the example scenes (see :mod:`render.demo`)."""

import sys

from render.demo import main

sys.exit(main())
