"""`python -m ioc`: the `ioc` command line."""

import sys

from ioc.cli.main import main

sys.exit(main())
