"""SIGINT/SIGTERM as a request to stop at the next convenient point, for the node
(``tyre_ros.node.main``) and the tools (``tyre-ros play``). Standard library only: the
tools import it without rclpy."""

from __future__ import annotations

import signal
import time
from types import FrameType, TracebackType
from typing import Any

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
SLEEP_SLICE_S = 0.05  #: longest sleep between two looks at a stop request


class StopRequest:
    """SIGINT/SIGTERM as a request to stop between two callbacks (or two waits).

    rclpy's own handlers (and Python's default SIGINT handler) raise ``KeyboardInterrupt``
    wherever the main thread happens to be, which can be half-way through a tick. These
    handlers only note the signal; the spin loop stops when the running callback returns.
    A second signal raises ``KeyboardInterrupt`` at once, for a node that does not stop.

    :meth:`install` sets the handlers for good (the node); as a context manager the previous
    handlers come back on exit (the tools). :meth:`sleep` sleeps in short slices and returns
    early on a stop, so no wait (``play --rate 1e-9``) outlasts a signal.
    """

    def __init__(self) -> None:
        self.signal: int | None = None
        self._previous: dict[int, Any] = {}

    def install(self) -> None:
        for sig in STOP_SIGNALS:
            self._previous[sig] = signal.signal(sig, self._handle)

    def __enter__(self) -> StopRequest:
        self.install()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.signal is not None:
            raise KeyboardInterrupt
        self.signal = signum

    @property
    def requested(self) -> bool:
        return self.signal is not None

    @property
    def name(self) -> str:
        return signal.Signals(self.signal).name if self.signal is not None else ''

    def sleep(self, seconds: float) -> bool:
        """Sleep up to ``seconds``; False when a stop was requested (at once or meanwhile)."""
        deadline = time.monotonic() + max(0.0, seconds)
        while not self.requested:
            left = deadline - time.monotonic()
            if left <= 0:
                return True
            time.sleep(min(left, SLEEP_SLICE_S))
        return False
