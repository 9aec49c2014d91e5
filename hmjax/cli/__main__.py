"""``python -m hmjax.cli ...``: the same as the ``hmjax`` command."""

import sys

from hmjax.cli import main

sys.exit(main())
