"""A Ctrl-C swallowed on its way (as by a C extension that clears the error) is raised again
at the next check, once; one acted on is not raised twice."""

from __future__ import annotations

import os
import signal

import pytest

from companion.interrupts import Interrupts


def _swallowed_sigint() -> None:
    try:
        os.kill(os.getpid(), signal.SIGINT)
        signal.pthread_sigmask(signal.SIG_BLOCK, [])  # a C call: the handler runs by now
    except KeyboardInterrupt:
        pass  # what the extension did


def test_a_swallowed_interrupt_is_raised_at_the_next_check_once():
    with Interrupts() as stop:
        stop.check()  # nothing pending
        _swallowed_sigint()
        with pytest.raises(KeyboardInterrupt):
            stop.check()
        stop.check()  # raised once only


def test_an_interrupt_acted_on_is_not_raised_again_and_handlers_are_restored():
    before = signal.getsignal(signal.SIGINT)
    with Interrupts() as stop:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            signal.pthread_sigmask(signal.SIG_BLOCK, [])
        stop.acknowledge()
        stop.check()
        assert stop.received == 1
    assert signal.getsignal(signal.SIGINT) is before
