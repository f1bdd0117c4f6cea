"""``python -m warpmedia``: the ``warpmedia`` command."""

import sys

from warpmedia.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
