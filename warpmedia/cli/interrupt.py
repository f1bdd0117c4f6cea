"""Ctrl-C for the command line: exit 130 at any moment, keeping what was rendered.

Before a frame has a finished pass there is nothing of it to keep: SIGINT
removes the temporaries of the outputs not yet written and exits 130 at once,
silently (``os._exit``, so that no library between here and the signal, pxr
included, can catch or print a KeyboardInterrupt). Once a pass is done,
SIGINT sets ``stop`` and the render ends after the current pass; the image so
far is written, and the command exits 130. While outputs are renamed into
place, SIGINT waits for that to finish.

For the tests, which send a real SIGINT at known moments:
``WARPMEDIA_TEST_PAUSE_AT=MOMENT[:N]`` (start, import, load, compile, pass; the
N-th time, default the first) makes the command print ``warpmedia: test pause
at MOMENT`` on stderr and wait there, and
``WARPMEDIA_TEST_MARKERS=1`` prints ``warpmedia: test at MOMENT`` at each one
without waiting.
"""

import os
import signal
import sys
import threading

EXIT_INTERRUPTED = 130
PAUSE_SECONDS = 60.0


class Interrupts:
    """The command's SIGINT handling (``install`` once, in the main thread)."""

    def __init__(self):
        self.stop = threading.Event()
        self.keep = False  # a pass of the current frame is done: stop after the pass instead of exiting
        self.deferred = False  # outputs are being renamed into place: do not exit in the middle
        self.pending = []  # PendingOutputs whose temporaries an immediate exit removes
        self.reached = {}  # moment -> times reached (for the test pauses)

    def install(self):
        signal.signal(signal.SIGINT, self._on_sigint)

    def _on_sigint(self, signum, frame):
        self.stop.set()
        if self.keep or self.deferred:
            return
        self.exit_now()

    def exit_now(self):
        for outputs in self.pending:
            outputs.discard()
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(EXIT_INTERRUPTED)

    def run(self, work):
        """``work()`` in a worker thread, the main thread waiting: a Ctrl-C during a long native call
        (a kernel compile holds the main thread until it returns) then acts at once. Returns its result."""
        outcome = {}

        def target():
            try:
                outcome["value"] = work()
            except BaseException as e:  # noqa: BLE001 - handed back to the main thread
                outcome["error"] = e

        worker = threading.Thread(target=target, name="warpmedia-work", daemon=True)
        worker.start()
        while worker.is_alive():
            worker.join(0.05)
        if "error" in outcome:
            raise outcome["error"]
        return outcome["value"]

    def pause_at(self, moment):
        """For the tests: say where the command is, and wait here when ``WARPMEDIA_TEST_PAUSE_AT`` names this moment."""
        if os.environ.get("WARPMEDIA_TEST_MARKERS"):
            sys.stderr.write(f"warpmedia: test at {moment}\n")
            sys.stderr.flush()
        self.reached[moment] = self.reached.get(moment, 0) + 1
        wanted, _, nth = os.environ.get("WARPMEDIA_TEST_PAUSE_AT", "").partition(":")
        if wanted != moment or self.reached[moment] != int(nth or 1):
            return
        sys.stderr.write(f"warpmedia: test pause at {moment}\n")
        sys.stderr.flush()
        self.stop.wait(PAUSE_SECONDS)
