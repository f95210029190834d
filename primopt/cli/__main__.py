"""``python -m primopt.cli``: the ``primopt`` command.

May use: :mod:`primopt.cli`.
"""

import sys

from primopt.cli import main

sys.exit(main())
