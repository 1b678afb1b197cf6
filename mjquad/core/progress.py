"""A small progress line on stderr for long work (sims, scans, renders).

Silent when stderr is not a terminal unless ``force`` is set, so logs and tests stay clean; a
final line is always printed when ``force`` or a terminal is present.
"""

from __future__ import annotations

import sys
import time


class Progress:
    """``with Progress(total, "scan") as p: ... p.update(k)``; rate-limited to ~5 updates/s."""

    def __init__(self, total: float, label: str, unit: str = "", force: bool = False, stream=None, rate: bool = False):
        self.rate = rate  # also show the rate, units per second (sweeps)
        self.total = float(total) if total else 1.0
        self.label = label
        self.unit = unit
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()
        self.enabled = force or self.tty
        self._next_decile = 0.1  # off a terminal (logs, CI): one line per 10 %
        self._t0 = time.perf_counter()
        self._last = 0.0
        self.done = 0.0

    def __enter__(self):
        return self

    def update(self, done: float) -> None:
        self.done = done
        if not self.enabled:
            return
        now = time.perf_counter()
        frac = min(max(done / self.total, 0.0), 1.0)
        if self.tty and now - self._last < 0.2 and done < self.total:
            return
        if not self.tty and frac + 1e-12 < self._next_decile:
            return
        if not self.tty:
            self._next_decile = (int(frac * 10 + 1e-9) + 1) / 10
        self._last = now
        bar = "#" * int(frac * 30)
        elapsed = now - self._t0
        eta = elapsed * (1 - frac) / frac if frac > 0 else float("nan")
        speed = f"  {done / elapsed:.3g}{self.unit}/s" if self.rate and elapsed > 0 else ""
        self.stream.write(
            ("\r" if self.tty else "") + f"{self.label} [{bar:<30}] {frac * 100:5.1f}%  {done:.6g}/{self.total:.6g}{self.unit}"
            f"{speed}  {elapsed:5.1f}s elapsed, ~{eta:4.0f}s left " + ("" if self.tty else "\n")
        )
        self.stream.flush()

    def __exit__(self, *exc):
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()
        return False
