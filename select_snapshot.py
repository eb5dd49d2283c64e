"""``python select_snapshot.py ...`` from a checkout: the same command as ``mjx-strike-select`` and
``python -m mjx_strike.select_snapshot`` (:mod:`mjx_strike.select_snapshot`)."""

import sys

from mjx_strike.select_snapshot import main

if __name__ == "__main__":
    sys.exit(main())
