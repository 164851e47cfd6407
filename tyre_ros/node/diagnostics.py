"""Per-wheel counters and their ``/diagnostics`` status (no diagnostic_updater needed).

Levels, per wheel and diagnostics period:

* ``STALE`` -- an input is missing or older than ``input_timeout``: no force is published.
* ``ERROR`` -- every computation of the period had invalid inputs (no wrench published).
* ``WARN``  -- some computations of the period had invalid inputs.
* ``OK``    -- otherwise.

Rates are counts over the real time since the previous report (``ReportClock``), not over
the nominal period: a report that comes late does not inflate them.

Status names and hardware ids carry the node's fully qualified name, as diagnostic_updater
does, so that nodes in ``/car1`` and ``/car2`` never collide on ``/diagnostics``:
``/car1/tyre_node: fl`` with hardware_id ``/car1/tyre_node/fl`` (``status_name``,
``hardware_id``).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from tyre_ros.core.conventions import Status, status_text
from tyre_ros.core.sync import ALL_INPUTS, Freshness

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


def status_name(node_fqn: str, subject: str) -> str:
    """``<fully qualified node name>: <subject>``, e.g. ``/car1/tyre_node: fl``."""
    return f'{node_fqn}: {subject}'


def hardware_id(node_fqn: str, subject: str) -> str:
    """A hardware id unique across nodes: ``/car1/tyre_node/fl`` (spaces become ``_``)."""
    return f'{node_fqn.rstrip("/")}/{subject.replace(" ", "_")}'


class ReportClock:
    """When the next ``/diagnostics`` report is due, on the monotonic clock.

    The node asks ``due_ns`` from two places: its diagnostics timer (which alone serves an
    idle node) and its input path, one comparison per input. The EventsExecutor runs
    timers through the same FIFO queue as the subscriptions, and a timer needs two trips
    through it (its wake-up, then its dispatch), so under an input flood a timer waits
    behind the whole backlog; the input path keeps the 1 Hz there. ``take`` starts a new
    period and returns the real length of the one that ends.
    """

    #: a timer that fires this little ahead of the due time still reports
    TOLERANCE_NS = 50_000_000

    def __init__(self, period_s: float,
                 now_ns: Callable[[], int] = time.monotonic_ns) -> None:
        self.period_ns = round(period_s * 1e9)
        self._now_ns = now_ns
        self.last_ns = now_ns()
        self.due_ns = self.last_ns + self.period_ns

    def take(self, now_ns: int | None = None) -> float | None:
        """Seconds since the previous report if a report is due now (the new period starts
        now), else None."""
        now = self._now_ns() if now_ns is None else now_ns
        if now < self.due_ns - self.TOLERANCE_NS:
            return None
        elapsed = (now - self.last_ns) / 1e9
        self.last_ns = now
        self.due_ns = now + self.period_ns
        return elapsed


class ReportGuard:
    """A thread that publishes the report when the executor is late with it.

    After a flood the EventsExecutor drains its backlog of events whose messages DDS has
    already dropped: no input callback runs and the timer waits behind them, for seconds.
    The executor releases the GIL between events, so this thread gets to run: every
    ``poll_s`` it looks at the clock and calls ``publish`` (which must serialise itself
    against the executor's own reports) once the report is ``lateness_s`` overdue. It never
    runs while the executor keeps up.
    """

    def __init__(self, clock: ReportClock, publish: Callable[[], object], *,
                 lateness_s: float = 0.5, poll_s: float = 0.25) -> None:
        self._clock = clock
        self._publish = publish
        self._lateness_ns = round(lateness_s * 1e9)
        self._poll_s = poll_s
        self._stop = threading.Event()
        self.published = 0  #: reports this thread published
        self._thread = threading.Thread(target=self._run, name='tyre_node-diagnostics-guard',
                                        daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        """Stop and join the thread (idempotent)."""
        self._stop.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join()

    def _run(self) -> None:
        while not self._stop.wait(self._poll_s):
            if time.monotonic_ns() < self._clock.due_ns + self._lateness_ns:
                continue
            try:
                self._publish()
            except Exception:  # noqa: BLE001 - e.g. the context shut down: stop quietly
                return
            self.published += 1


@dataclass
class WheelCounters:
    """What happened to one wheel since start (monotonic counters) and in the last period."""

    computed: int = 0
    published: int = 0
    invalid: dict[int, int] = field(default_factory=dict)
    invalid_total: int = 0
    last_reason: str = ''
    incompatible_qos: int = 0
    # snapshot at the previous report, for rates and per-period levels
    _prev_received: dict[str, int] = field(default_factory=lambda: dict.fromkeys(ALL_INPUTS, 0))
    _prev_computed: int = 0
    _prev_invalid: int = 0

    def count_invalid(self, code: int) -> None:
        """Count one computation rejected by the model with status ``code``."""
        self.invalid[code] = self.invalid.get(code, 0) + 1
        self.invalid_total += 1
        self.last_reason = status_text(code)


def wheel_status(name: str, hardware_id: str, counters: WheelCounters, freshness: Freshness,
                 received: Mapping[str, int], period_s: float, model: str,
                 withheld_stale: int, extra: Sequence[tuple[str, str]] = ()
                 ) -> DiagnosticStatus:
    """The status of one wheel; advances the counters' period snapshot.

    ``received`` counts the messages of each input since start (``InputSync`` keeps them);
    ``extra`` key/values are appended (the tyre dynamics of ``WheelDynamics.summary``).
    """
    c = counters
    computed = c.computed - c._prev_computed
    invalid = c.invalid_total - c._prev_invalid
    period_s = max(period_s, 1e-9)  # the real time since the previous report
    rates = {n: (received[n] - c._prev_received[n]) / period_s for n in ALL_INPUTS}
    c._prev_received = dict(received)
    c._prev_computed = c.computed
    c._prev_invalid = c.invalid_total

    if not freshness.fresh:
        level = STALE
        parts = []
        if freshness.missing:
            parts.append('no ' + ', '.join(freshness.missing) + ' received')
        if freshness.stale:
            parts.append('stale ' + ', '.join(freshness.stale))
        message = 'inputs ' + '; '.join(parts)
    elif computed and invalid >= computed:
        level, message = ERROR, f'invalid inputs: {c.last_reason}'
    elif invalid:
        level = WARN
        message = f'{invalid} of {computed} computations had invalid inputs: {c.last_reason}'
    else:
        level, message = OK, 'ok'

    values = [KeyValue(key='model', value=model)]
    values += [KeyValue(key=f'rate {n} [Hz]', value=f'{rates[n]:.1f}') for n in ALL_INPUTS]
    values += [KeyValue(key=f'age {n} [s]', value=f'{age:.3f}')
               for n, age in freshness.age.items()]
    values += [
        KeyValue(key='computations', value=str(c.computed)),
        KeyValue(key='wrenches published', value=str(c.published)),
        KeyValue(key='withheld (stale inputs)', value=str(withheld_stale)),
        KeyValue(key='invalid inputs', value=str(c.invalid_total)),
        KeyValue(key='last invalid reason', value=c.last_reason),
        KeyValue(key='incompatible QoS events', value=str(c.incompatible_qos)),
    ]
    for code, count in sorted(c.invalid.items()):
        values.append(KeyValue(key=f'invalid: {_status_name(code)}', value=str(count)))
    values += [KeyValue(key=k, value=v) for k, v in extra]
    return DiagnosticStatus(level=level, name=name, message=message, hardware_id=hardware_id,
                            values=values)


def _status_name(code: int) -> str:
    try:
        return Status(code).name.lower()
    except ValueError:
        return f'status_{code}'
