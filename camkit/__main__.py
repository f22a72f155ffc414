"""``python -m camkit``: the command line (see :mod:`camkit.cli`)."""
import sys

from camkit.cli import main

if __name__ == "__main__":
    sys.exit(main())
