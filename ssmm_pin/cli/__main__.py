"""``python -m ssmm_pin.cli``: the ``ssmm-pin`` command."""

import sys

from ssmm_pin.cli.app import main

if __name__ == "__main__":
    sys.exit(main())
