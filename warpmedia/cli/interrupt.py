"""Ctrl-C and SIGTERM for the command line: exit at any moment, keeping what was rendered.

SIGINT (Ctrl-C) and SIGTERM (``kill``, a farm's job manager) do the same,
and the exit status says which came: 130 for SIGINT, 143 for SIGTERM (128 +
the signal's number, as a shell reports a process the signal ended).

Before a frame has a finished pass there is nothing of it to keep: the signal
removes the temporaries of the outputs not yet written and exits at once,
silently (``os._exit``, so that no library between here and the signal, pxr
included, can catch or print a KeyboardInterrupt). Once a pass is done, the
first signal sets ``stop`` and the render ends after the current pass; the
image so far is written, and the command exits. A second signal exits at
once, with the frames already written kept and the current one's temporaries
removed. Only while outputs are renamed into place (a few renames) does a
signal wait for that to finish.

``finish`` ends an interrupted command: it flushes the streams and leaves
with ``os._exit``, after every file is written and closed, so that nothing in
interpreter finalisation (worker threads, native libraries' destructors)
delays the exit.

``pause_at(moment)`` marks the moments the tests send signals at (start,
import, load, compile, pass). It calls ``hook(moment)``, which does nothing in
the shipped command; the tests run the command through their own entry point
(``tests/cli_hooks.py``), which sets a hook that can announce a moment and
wait there.
"""

import os
import signal
import sys
import threading

EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
EXIT_STATUS = {signal.SIGINT: EXIT_INTERRUPTED, signal.SIGTERM: EXIT_TERMINATED}


class Interrupts:
    """The command's SIGINT and SIGTERM handling (``install`` once, in the main thread)."""

    def __init__(self):
        self.stop = threading.Event()
        self.keep = False  # a pass of the current frame is done: stop after the pass instead of exiting
        self.deferred = False  # outputs are being renamed into place: do not exit in the middle
        self.pending = []  # PendingOutputs whose temporaries an immediate exit removes
        self.signum = None  # the first signal received
        self.hook = None  # the tests' hook at each pause_at moment (None in the shipped command)

    def install(self):
        for signum in EXIT_STATUS:
            signal.signal(signum, self._on_signal)

    @property
    def status(self):
        """The exit status of an interrupted command: 130 after SIGINT, 143 after SIGTERM."""
        return EXIT_STATUS.get(self.signum, EXIT_INTERRUPTED)

    def _on_signal(self, signum, frame):
        second = self.stop.is_set()
        if self.signum is None:
            self.signum = signum
        self.stop.set()
        if self.deferred or (self.keep and not second):
            return
        self.exit_now()

    def exit_now(self):
        """Remove the temporaries not yet renamed into place and exit with the signal's status."""
        for outputs in self.pending:
            outputs.discard()
        self.finish(self.status)

    def finish(self, status):
        """Flush the streams and exit now, skipping interpreter finalisation (every output is closed by then)."""
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(status)

    def run(self, work, poll=None):
        """``work()`` in a worker thread, the main thread waiting: a signal during a long native call
        (a kernel compile, a render pass) then acts at once. ``poll(thread)`` is called as it waits.
        Returns its result."""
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
            if poll is not None:
                poll(worker)
        if "error" in outcome:
            raise outcome["error"]
        return outcome["value"]

    def pause_at(self, moment):
        """A moment the tests may stop at: the hook's, if one is set."""
        if self.hook is not None:
            self.hook(moment)
