"""SIGTERM ends a command the way Ctrl-C does (``mjx_strike.termination``)."""

import os
import signal
import time

import pytest

from mjx_strike.termination import sigterm_as_interrupt


def test_sigterm_raises_keyboard_interrupt_inside_the_block_only(sigterm_guard):
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        with sigterm_as_interrupt():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # interrupted by the handler
    assert signal.getsignal(signal.SIGTERM) is sigterm_guard
