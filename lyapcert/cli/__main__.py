"""``python -m lyapcert.cli``: the ``lyapcert`` command."""

import sys

from . import main

sys.exit(main())
