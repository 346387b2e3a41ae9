"""`python -m hauv`: the same as the `hauv` command."""

import sys

from .cli import main

sys.exit(main())
