"""``python -m rzda_compare`` is the ``rzda`` command."""

import sys

from .cli import main

sys.exit(main())
