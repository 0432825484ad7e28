"""``python -m vtt.cli``: the same as the ``vtt`` command."""

import sys

from vtt.cli import main

sys.exit(main())
