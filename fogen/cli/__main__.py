"""`python -m fogen.cli`: the `fogen` command."""

import sys

from fogen.cli import main

sys.exit(main())
