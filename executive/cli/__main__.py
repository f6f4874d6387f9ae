"""`python -m executive.cli`: the `geff` command."""

import sys

from executive.cli import main

sys.exit(main())
