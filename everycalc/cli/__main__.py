"""``python -m everycalc.cli``: the same as the ``everycalc`` command."""
import sys

from . import main

sys.exit(main())
