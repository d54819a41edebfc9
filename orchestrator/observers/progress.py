"""One progress bar, for a run (:class:`Progress`, an observer) and for a campaign.

Drawn on a terminal stream only (stderr by default), redrawn in place with a carriage return.
"""
from __future__ import annotations

import sys
import time

from ..master import Observer

__all__ = ["ProgressBar", "Progress", "hms"]


def hms(seconds: float) -> str:
    """``m:ss``, or ``h:mm:ss`` from an hour on."""
    s = int(seconds)
    if s >= 3600:
        return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
    return f"{s // 60}:{s % 60:02d}"


class ProgressBar:
    """``[#####.....] text`` on ``stream``; nothing unless ``enabled`` and ``stream`` is a
    terminal (``force`` draws on any stream, for tests)."""

    def __init__(self, stream=None, enabled: bool = True, width: int = 30, force: bool = False):
        self.stream = stream or sys.stderr
        self.enabled = enabled and (force or getattr(self.stream, "isatty", lambda: False)())
        self.width = width
        self.t0 = time.monotonic()
        self._last = 0

    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    def draw(self, fraction: float, text: str) -> None:
        if not self.enabled:
            return
        fill = int(self.width * min(max(fraction, 0.0), 1.0))
        line = f"[{'#' * fill}{'.' * (self.width - fill)}] {text}"
        self.stream.write("\r" + line.ljust(self._last))
        self._last = len(line)
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


class Progress(Observer):
    """The run's progress bar, redrawn every ``every`` steps."""

    def __init__(self, stream=None, every: int = 250, width: int = 30):
        self.bar = ProgressBar(stream, True, width, force=stream is not None)
        self.every = every

    def start(self, info) -> None:
        self.n = max(1, info.n_steps)
        self.t_end = info.start_time + info.n_steps * info.step_size
        self._draw(0, info.start_time)

    def _draw(self, k: int, t: float) -> None:
        self.bar.draw(k / self.n, f"{100 * k / self.n:5.1f} %  t = {t:7.3f} / {self.t_end:g} s")

    def observe(self, k, t, outputs):
        if k % self.every == 0:
            self._draw(k, t)
        return None

    def finish(self, result) -> None:
        self._draw(result.steps, result.stop_time)
        self.bar.close()
