"""``python -m jaxwear.report``: see :mod:`jaxwear.report`."""

import sys

from . import main

sys.exit(main())
