"""``python -m rlaf_learn.cli``: the ``rlaf`` command without its console script."""

import sys

from rlaf_learn.cli import main

sys.exit(main())
