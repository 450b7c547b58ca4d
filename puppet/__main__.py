"""`python -m puppet`: the same command line as the `puppet` script."""

import sys

from puppet.cli import main

if __name__ == "__main__":
    sys.exit(main())
