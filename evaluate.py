"""``python evaluate.py ...`` from a checkout: the same command as ``mjx-strike-evaluate`` and
``python -m mjx_strike.evaluate`` (:mod:`mjx_strike.evaluate`)."""

import sys

from mjx_strike.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
