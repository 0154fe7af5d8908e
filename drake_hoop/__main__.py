"""``python -m drake_hoop``: the ``drake-hoop`` command line (`drake_hoop.app.cli`)."""

import sys

from drake_hoop.app.cli import main

__all__: list[str] = []

if __name__ == "__main__":
    sys.exit(main())
