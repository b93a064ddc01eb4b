"""``python -m morph.train``."""

import sys

from morph.train.cli import main

sys.exit(main())
