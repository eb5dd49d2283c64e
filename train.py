"""``python train.py ...`` from a checkout: the same command as ``mjx-strike-train`` and
``python -m mjx_strike.train`` (:mod:`mjx_strike.train`)."""

import sys

from mjx_strike.train import main

if __name__ == "__main__":
    sys.exit(main())
