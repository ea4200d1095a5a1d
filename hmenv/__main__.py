"""``python -m hmenv``: the ``hmenv`` command."""

import sys

from .cli import main

sys.exit(main())
