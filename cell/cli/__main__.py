"""`python -m cell.cli`: the hrc-cell command line."""

import sys

from cell.cli.main import main

sys.exit(main())
