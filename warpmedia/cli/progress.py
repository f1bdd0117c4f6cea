"""The render's progress bar: one line on stderr, redrawn in place, never wider than the terminal.

Where stderr is not a terminal (a log file, a pipe, a farm's job output) the
bar writes plain lines instead, no carriage returns: one every
``LOG_SECONDS``, the first pass's, and the last one.
"""

import shutil
import sys
import time

MIN_BAR = 10
REDRAW_SECONDS = 0.2
LOG_SECONDS = 10.0


class ProgressBar:
    """``progress`` callback for ``Renderer.render``: spp, samples per second and ETA.

    ``label`` (a frame number, "reference") goes before the bar. The line is cut
    to the terminal's width (``shutil.get_terminal_size``, which honours
    ``COLUMNS``), the bar shrinking first, so that it never wraps.
    """

    def __init__(self, stream=sys.stderr, label=""):
        self.stream = stream
        self.label = label
        self.last = None
        self.drawn = False
        self.tty = _isatty(stream)
        self.unwritten = None  # the last state not written as a plain line (written by close)

    def __call__(self, spp_done, spp_target, elapsed, samples_per_second, budget=None):
        now = time.monotonic()
        final = spp_target is not None and spp_done >= spp_target
        interval = REDRAW_SECONDS if self.tty else LOG_SECONDS
        if self.last is not None and now - self.last < interval and not final:
            self.unwritten = (spp_done, spp_target, elapsed, samples_per_second, budget)
            return
        self.last = now
        self.unwritten = None
        if spp_target:
            frac = min(spp_done / spp_target, 1.0)
        elif budget:
            frac = min(elapsed / budget, 1.0)
        else:
            frac = 0.0
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        text = self.line(spp_done, spp_target, samples_per_second, eta, frac)
        if self.tty:
            self.stream.write("\r" + text)
            self.drawn = True
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def line(self, spp_done, spp_target, samples_per_second, eta, frac):
        """The bar's text, at most the terminal's width less one column (a full line would wrap on some terminals)."""
        columns = max(shutil.get_terminal_size(fallback=(80, 24)).columns - 1, 1)
        label = f"{self.label} " if self.label else ""
        target = f"/{spp_target}" if spp_target else ""
        text = f" {spp_done}{target} spp  {samples_per_second / 1e6:.2f} M samples/s  ETA {eta:.1f} s"
        width = min(30, columns - len(label) - len(text) - 2)
        if width >= MIN_BAR:
            filled = int(width * frac)
            return f"{label}[{'#' * filled}{'-' * (width - filled)}]{text}"[:columns]
        return f"{label}{text.strip()}"[:columns]

    def close(self):
        if self.unwritten is not None and not self.tty:
            state, self.unwritten, self.last = self.unwritten, None, None
            self(*state)
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False


def _isatty(stream):
    try:
        return stream.isatty()
    except (AttributeError, ValueError):
        return False
