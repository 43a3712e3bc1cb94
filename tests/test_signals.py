"""SIGINT/SIGTERM outside a single run (demcouple/signals.py): the signal unwinds to the code that stops the
points at a checkpoint, and the command says so in one line with the shell's exit status."""
from __future__ import annotations

import os
import signal
import time

import pytest

from demcouple.signals import EXIT_SIGNAL, Interrupted, main_stopping_points, raise_on_signals


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_raise_on_signals_raises_interrupted_and_restores_the_handlers(sig):
    before = signal.getsignal(sig)
    with pytest.raises(Interrupted) as caught:
        with raise_on_signals():
            os.kill(os.getpid(), sig)
            time.sleep(1.0)  # the handler runs at the next bytecode of the main thread
    assert caught.value.reason == signal.Signals(sig).name
    assert signal.getsignal(sig) is before


def test_a_campaign_script_interrupted_by_sigterm_says_so_in_one_line_and_exits_143(capsys):
    def main(argv):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(1.0)
        return 0

    assert main_stopping_points(main, [], name="paper") == EXIT_SIGNAL["SIGTERM"] == 143
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("paper: interrupted by SIGTERM") and "resume" in err[0]
