"""`python -m ftismc_drake.cli`: the same as the `ftismc` command."""

import sys

from ftismc_drake.cli import main

sys.exit(main())
