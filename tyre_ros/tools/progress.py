"""A small progress line on stderr for long jobs (no dependency)."""

from __future__ import annotations

import sys
import time


class Progress:
    """``Progress(total, 'reading')(done)`` redraws at most every ``every`` seconds."""

    def __init__(self, total: int, label: str, *, every: float = 0.5,
                 enabled: bool | None = None) -> None:
        self.total = max(total, 1)
        self.label = label
        self.every = every
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._last = 0.0
        self._start = time.monotonic()

    def __call__(self, done: int) -> None:
        now = time.monotonic()
        if not self.enabled or now - self._last < self.every:
            return
        self._last = now
        frac = min(done / self.total, 1.0)
        bar = '#' * int(frac * 30)
        rate = done / max(now - self._start, 1e-9)
        sys.stderr.write(f'\r{self.label} [{bar:<30s}] {frac * 100:5.1f}% '
                         f'{done}/{self.total} ({rate:,.0f}/s)')
        sys.stderr.flush()

    def done(self) -> None:
        if self.enabled:
            self._last = 0.0
            self(self.total)
            sys.stderr.write('\n')
