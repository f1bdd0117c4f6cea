"""The render's progress bar: one line on stderr, redrawn in place, never wider than the terminal."""

import shutil
import sys
import time

MIN_BAR = 10
REDRAW_SECONDS = 0.2


class ProgressBar:
    """``progress`` callback for ``Renderer.render``: spp, samples per second and ETA.

    ``label`` (a frame number, "reference") goes before the bar. The line is cut
    to the terminal's width (``shutil.get_terminal_size``, which honours
    ``COLUMNS``), the bar shrinking first, so that it never wraps.
    """

    def __init__(self, stream=sys.stderr, label=""):
        self.stream = stream
        self.label = label
        self.last = 0.0
        self.drawn = False

    def __call__(self, spp_done, spp_target, elapsed, samples_per_second, budget=None):
        now = time.monotonic()
        final = spp_target is not None and spp_done >= spp_target
        if now - self.last < REDRAW_SECONDS and not final:
            return
        self.last = now
        if spp_target:
            frac = min(spp_done / spp_target, 1.0)
        elif budget:
            frac = min(elapsed / budget, 1.0)
        else:
            frac = 0.0
        eta = elapsed / frac - elapsed if frac > 0 else float("nan")
        self.stream.write("\r" + self.line(spp_done, spp_target, samples_per_second, eta, frac))
        self.stream.flush()
        self.drawn = True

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
        if self.drawn:
            self.stream.write("\n")
            self.stream.flush()
            self.drawn = False
