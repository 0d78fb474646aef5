"""Progress on a terminal, shared by ``trajgen run`` and ``trajgen batch``.

Only on a TTY: a one-line bar redrawn in place on stderr (``\\r`` and erase-line), with log
lines printed above it. When the stream is not a terminal (cron, Make, a pipe) the bar is never
drawn, so logs stay clean.
"""

from __future__ import annotations

import shutil
import time
from typing import TextIO


class TerminalBar:
    """A status bar on ``stream`` (drawn only when ``tty``) and log lines above it."""

    def __init__(self, stream: TextIO, tty: bool | None = None, min_interval_s: float = 0.0) -> None:
        self.stream = stream
        self.tty = stream.isatty() if tty is None else tty
        self.shown = False
        self.min_interval_s = min_interval_s
        self._last = -float("inf")

    def line(self, text: str) -> None:
        """A log line (the bar, if shown, is cleared first and redrawn by the next :meth:`bar`)."""
        if self.tty:
            self.stream.write("\r\x1b[K")
        self.stream.write(text + "\n")
        self.stream.flush()

    def bar(self, done: int, total: int, text: str = "", force: bool = False) -> None:
        """``[####....] done/total text``, at most every ``min_interval_s`` unless ``force``."""
        if not self.tty:
            return
        now = time.monotonic()
        if not force and now - self._last < self.min_interval_s:
            return
        self._last = now
        cols = shutil.get_terminal_size((80, 20)).columns
        width = max(10, min(40, cols - 40))
        fill = int(width * done / max(total, 1))
        head = f"[{'#' * fill}{'.' * (width - fill)}] {done}/{total}"
        room = max(0, cols - len(head) - 3)
        self.stream.write(f"\r\x1b[K{head}{('  ' + text)[:room] if text else ''}")
        self.stream.flush()
        self.shown = True

    def close(self) -> None:
        """Erase the bar (before the final summary line)."""
        if self.tty and self.shown:
            self.stream.write("\r\x1b[K")
            self.stream.flush()
            self.shown = False


def format_eta(seconds: float) -> str:
    """``12 s``, ``3 min 05 s``."""
    s = max(0, int(round(seconds)))
    return f"{s} s" if s < 60 else f"{s // 60} min {s % 60:02d} s"


class WaypointProgress:
    """``NullSpaceIntegrator.on_waypoint(index, count, s_mm)`` → the bar: waypoints, s, ETA.

    ETA = elapsed · (count − done) / done since the current start began; when the index goes
    back, the integrator is trying another start (a seed), which the bar says. After the last
    waypoint the job still retimes, writes, verifies and reports: the bar says so.
    """

    def __init__(self, bar: TerminalBar, clock=time.monotonic) -> None:
        self.bar = bar
        self.clock = clock
        self.start = 1
        self.t0 = clock()
        self.last = -1

    def __call__(self, index: int, count: int, s_mm: float) -> None:
        now = self.clock()
        if index < self.last:
            self.start += 1
            self.t0 = now
        self.last = index
        done = index + 1
        elapsed = now - self.t0
        start = f"start {self.start}, " if self.start > 1 else ""
        if done >= count:
            self.bar.bar(done, count, f"{start}s = {s_mm:.0f} mm; retiming, writing, verifying", force=True)
            return
        eta = format_eta(elapsed * (count - done) / done) if done > 2 else "…"
        self.bar.bar(done, count, f"waypoints, {start}s = {s_mm:.0f} mm, ETA {eta}")
