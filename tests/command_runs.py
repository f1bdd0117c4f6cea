"""The warpmedia command in a subprocess, for the command-line tests: waits for events, never for a machine's speed.

``Child`` runs the command through the tests' entry point (``cli_hooks.py``)
and reads its stderr line by line in a thread, so that a test waits for a
line or for the exit, with ``WAIT_SECONDS`` only as a guard against a hung
child. Pytest answers Ctrl-C at once during those waits, and
``kill_children`` (an autouse fixture where it is imported) kills a child
still running when its test ends.
"""

import atexit
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

HOOKS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "cli_hooks.py")
# the longest any one wait may take: a loaded machine's compile, never a bound on speed
WAIT_SECONDS = 900


def command(*args):
    """The command through the tests' entry point, whose hooks announce the moments signals are sent at."""
    return [sys.executable, HOOKS, *map(str, args)]


def shipped(*args):
    """The command as users run it (``python -m warpmedia``): no test hooks."""
    return [sys.executable, "-m", "warpmedia", *map(str, args)]


def run(*args, env=None, timeout=WAIT_SECONDS, argv=shipped):
    return subprocess.run(argv(*args), capture_output=True, text=True, timeout=timeout, env={**os.environ, **(env or {})})


class Child:
    """The command running in a subprocess, its stderr read line by line by a thread, so that waits are for events."""

    running = []

    def __init__(self, args, env=None):
        self.proc = subprocess.Popen(command(*args), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env={**os.environ, **(env or {})})
        self.lines = []
        self.closed = False
        self.changed = threading.Condition()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()
        Child.running.append(self)

    def _read(self):
        for line in self.proc.stderr:
            with self.changed:
                self.lines.append(line)
                self.changed.notify_all()
        with self.changed:
            self.closed = True
            self.changed.notify_all()

    @property
    def err(self):
        with self.changed:
            return "".join(self.lines)

    def wait_for(self, text, timeout=WAIT_SECONDS):
        """Wait until a line of stderr contains ``text``; returns stderr so far."""
        deadline = time.monotonic() + timeout
        with self.changed:
            while not any(text in line for line in self.lines):
                if self.closed:
                    raise AssertionError(f"{text!r} never came: the command ended with {self.proc.wait()}; stderr: {''.join(self.lines)!r}")
                left = deadline - time.monotonic()
                if left <= 0:
                    self.proc.kill()
                    raise AssertionError(f"{text!r} never came in {timeout} s; stderr so far: {''.join(self.lines)!r}")
                self.changed.wait(min(left, 1.0))
            return "".join(self.lines)

    def signal(self, signum=signal.SIGINT):
        self.proc.send_signal(signum)

    def finish(self, timeout=WAIT_SECONDS):
        """(exit status, all of stderr) once the command has ended."""
        status = self.proc.wait(timeout)
        self.reader.join(timeout)
        return status, self.err


def start(*args, env=None):
    return Child(args, env)


@pytest.fixture(autouse=True)
def kill_children():
    yield
    kill_running()


@atexit.register
def kill_running():
    """Kill the children still running (after their test, or when pytest ends on Ctrl-C)."""
    while Child.running:
        child = Child.running.pop()
        if child.proc.poll() is None:
            child.proc.kill()
            child.proc.wait()


