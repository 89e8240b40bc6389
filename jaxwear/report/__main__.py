"""``python -m jaxwear.report``: see :mod:`jaxwear.report`."""

import sys

from .._compilation_cache import enable_compilation_cache
from . import main

enable_compilation_cache()
sys.exit(main())
