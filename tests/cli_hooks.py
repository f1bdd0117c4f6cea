"""The warpmedia command with the tests' hooks: ``python tests/cli_hooks.py ARGS...`` runs ``warpmedia ARGS...``.

The shipped command ignores these variables; only this entry point reads them:

- ``WARPMEDIA_TEST_PAUSE_AT=MOMENT[:N]`` (start, import, load, compile, pass;
  the N-th time, default the first): print ``warpmedia: test pause at MOMENT``
  on stderr and wait there (until a signal, or PAUSE_SECONDS).
- ``WARPMEDIA_TEST_HOLD_AT=MOMENT``: print ``warpmedia: test hold at MOMENT``
  and stay there for PAUSE_SECONDS whatever comes, as a pass that does not end
  would; ``warpmedia: test saw the stop`` is printed when a signal sets the
  command's stop.
- ``WARPMEDIA_TEST_MARKERS=1``: print ``warpmedia: test at MOMENT`` at each
  moment, without waiting.
- ``WARPMEDIA_TEST_SLOW_EXIT=SECONDS``: an atexit handler that sleeps that
  long, standing for anything in interpreter finalisation that would delay the
  exit (an interrupted command must not run it).
"""

import atexit
import os
import sys
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from warpmedia.cli.common import INTERRUPTS  # noqa: E402
from warpmedia.cli.main import main  # noqa: E402

PAUSE_SECONDS = 600.0


class TestHook:
    """Announces moments and pauses at the one ``WARPMEDIA_TEST_PAUSE_AT`` names."""

    def __init__(self, environ):
        self.markers = bool(environ.get("WARPMEDIA_TEST_MARKERS"))
        wanted, _, nth = environ.get("WARPMEDIA_TEST_PAUSE_AT", "").partition(":")
        self.wanted, self.nth = wanted, int(nth or 1)
        self.hold = environ.get("WARPMEDIA_TEST_HOLD_AT")
        self.reached = {}

    def __call__(self, moment):
        if self.markers:
            say(f"test at {moment}")
        if moment == self.hold:
            say(f"test hold at {moment}")
            threading.Thread(target=report_the_stop, daemon=True).start()
            time.sleep(PAUSE_SECONDS)
        self.reached[moment] = self.reached.get(moment, 0) + 1
        if moment != self.wanted or self.reached[moment] != self.nth:
            return
        say(f"test pause at {moment}")
        INTERRUPTS.stop.wait(PAUSE_SECONDS)


def report_the_stop():
    INTERRUPTS.stop.wait()
    say("test saw the stop")


def say(text):
    sys.stderr.write(f"warpmedia: {text}\n")
    sys.stderr.flush()


TestHook.__test__ = False  # not a test class


if __name__ == "__main__":
    INTERRUPTS.hook = TestHook(os.environ)
    slow_exit = float(os.environ.get("WARPMEDIA_TEST_SLOW_EXIT", 0) or 0)
    if slow_exit:
        atexit.register(time.sleep, slow_exit)
    sys.exit(main(sys.argv[1:]))
