"""``python -m twinnav.cli``: the same as the ``twinnav`` command."""

import sys

from twinnav.cli import main

sys.exit(main())
