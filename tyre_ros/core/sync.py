"""When the node computes, and from which inputs: the pure input-alignment policy.

The node receives one scalar per message (``<wheel>/speed``, ``slip``, ``alpha``, ``fz`` and
optionally ``camber``). ``InputSync`` is a small state machine fed those events as
``(wheel, input_name, value, t_ns)``; it answers when to compute and with which values. It
holds no ROS types (numpy and the standard library only), so the offline replay tool can feed
it a recorded input stream (receive times as ``t_ns``) and reproduce exactly what the node
computed.

Policies (``publish_on``):

* ``all_inputs`` -- a wheel computes once every one of its inputs has been refreshed since
  that wheel's last output: a producer that publishes the four values each tick gets exactly
  one output per tick, computed from that tick's values.
* ``any_input`` -- a wheel computes on every input message, from the latest values, once
  each input has been received at least once.
* ``timer`` -- ``feed`` never computes; ``tick(t_ns)`` returns one sample per wheel whose
  inputs are all fresh (the node evaluates them in one vectorised call).

Staleness: an input received more than ``input_timeout`` seconds before the decision time
is stale; no sample is produced from it (``withheld_stale`` counts such decisions) and
``freshness`` says which inputs are missing or stale. Camber is optional: until a wheel has
received one it uses 0 rad; from the first camber message on it is an input like the others
(it must be fresh and, for ``all_inputs``, refreshed).

Per input, ``set_timeout(name, seconds)`` overrides ``input_timeout``; ``0`` means never
stale, for a value published once or latched (a constant load, a fixed camber): such an
input must have been received once, and ``all_inputs`` does not wait for it to be refreshed.

Refreshing is tracked with a sequence number per event, not with times, so two events with
the same ``t_ns`` (coarse clocks, replays) are still ordered.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from typing import Final

#: Inputs every wheel needs, in the order of ``Sample`` fields.
REQUIRED_INPUTS: Final[tuple[str, ...]] = ('speed', 'slip', 'alpha', 'fz')
#: Inputs a wheel may receive; they default to 0 until the first message.
OPTIONAL_INPUTS: Final[tuple[str, ...]] = ('camber',)
ALL_INPUTS: Final[tuple[str, ...]] = REQUIRED_INPUTS + OPTIONAL_INPUTS
#: ``publish_on`` values.
POLICIES: Final[tuple[str, ...]] = ('all_inputs', 'any_input', 'timer')

_NEVER: Final[int] = -1


@dataclass(frozen=True, slots=True)
class Sample:
    """The inputs of one computation for one wheel (MODEL.md section 1 units)."""

    wheel: str
    t_ns: int  #: decision time: the receive time of the last input, or the timer tick
    speed: float
    slip: float
    alpha: float
    fz: float
    camber: float = 0.0


@dataclass(frozen=True, slots=True)
class Freshness:
    """Which inputs of a wheel cannot be used at a given time, and their ages (s)."""

    missing: tuple[str, ...]
    stale: tuple[str, ...]
    age: dict[str, float]

    @property
    def fresh(self) -> bool:
        """True when every input the wheel needs is present and fresh."""
        return not self.missing and not self.stale


@dataclass(slots=True)
class WheelInputs:
    """Latest value, receive time and sequence number of each input of one wheel."""

    name: str
    value: dict[str, float] = field(default_factory=dict)
    t_ns: dict[str, int] = field(default_factory=dict)
    seq: dict[str, int] = field(default_factory=dict)
    received: dict[str, int] = field(default_factory=dict)
    needed: list[str] = field(default_factory=lambda: list(REQUIRED_INPUTS))
    last_output_seq: int = _NEVER
    outputs: int = 0
    withheld_stale: int = 0

    def __post_init__(self) -> None:
        for name in ALL_INPUTS:
            self.value[name] = 0.0
            self.t_ns[name] = _NEVER
            self.seq[name] = _NEVER
            self.received[name] = 0


def input_timeout_ns(seconds: float) -> int:
    """An ``input_timeout`` [s] as it is held: whole nanoseconds (rounded); must be > 0
    (``InputSync`` and ``WheelDynamics`` validate and round it here, so they agree)."""
    if not seconds > 0.0:
        raise ValueError(f'input_timeout {seconds!r} s must be > 0')
    return int(round(seconds * 1e9))


class InputSync:
    """The input-alignment state machine (see the module docstring)."""

    def __init__(self, wheels: Iterable[str], policy: str = 'all_inputs',
                 input_timeout: float = 0.5) -> None:
        names = list(wheels)
        if not names:
            raise ValueError('wheels is empty: need at least one wheel name')
        if len(set(names)) != len(names):
            raise ValueError(f'wheels {names!r} contains duplicates')
        if policy not in POLICIES:
            raise ValueError(f'publish_on {policy!r} is not one of {", ".join(POLICIES)}')
        self.policy: Final[str] = policy
        self.wheels: dict[str, WheelInputs] = {w: WheelInputs(w) for w in names}
        self._seq = 0
        self._timeout_ns = 0
        #: per-input overrides of the timeout [ns]; 0 = never stale (see ``set_timeout``)
        self._own_timeout_ns: dict[str, int] = {}
        self.input_timeout = input_timeout

    @property
    def input_timeout(self) -> float:
        """Inputs older than this (s) are stale."""
        return self._timeout_ns * 1e-9

    @input_timeout.setter
    def input_timeout(self, seconds: float) -> None:
        self._timeout_ns = input_timeout_ns(seconds)

    def set_timeout(self, name: str, seconds: float | None) -> None:
        """The timeout of input ``name`` [s], for every wheel: ``None`` = ``input_timeout``,
        ``0`` = never stale and not waited for by ``all_inputs`` once received."""
        if name not in ALL_INPUTS:
            raise ValueError(f'unknown input {name!r}; known: {", ".join(ALL_INPUTS)}')
        if seconds is None:
            self._own_timeout_ns.pop(name, None)
            return
        if not seconds >= 0.0:
            raise ValueError(f'{name} timeout {seconds!r} s must be >= 0 (0 = never stale)')
        self._own_timeout_ns[name] = int(round(seconds * 1e9))

    def set_timeouts(self, settings: Mapping[str, object]) -> None:
        """Every input's timeout from node settings ``timeout.<input>`` [s]: -1 (or absent)
        = ``input_timeout``, 0 = never stale (see ``set_timeout``)."""
        for name in ALL_INPUTS:
            value = settings.get('timeout.' + name, -1.0)
            own = float(value) if isinstance(value, (int, float)) else -1.0
            self.set_timeout(name, own if own >= 0.0 else None)

    def _timeout_of(self, name: str) -> int:
        return self._own_timeout_ns.get(name, self._timeout_ns)

    def feed(self, wheel: str, name: str, value: float, t_ns: int) -> Sample | None:
        """Record one input event; return the sample to compute now, if any."""
        try:
            w = self.wheels[wheel]
        except KeyError:
            raise ValueError(f'unknown wheel {wheel!r}; known: {", ".join(self.wheels)}') \
                from None
        if name not in w.seq:
            raise ValueError(f'unknown input {name!r}; known: {", ".join(ALL_INPUTS)}')
        self._seq += 1
        w.value[name] = value
        w.t_ns[name] = t_ns
        w.seq[name] = self._seq
        w.received[name] += 1
        if name not in w.needed:
            w.needed.append(name)
        policy = self.policy
        if policy == 'timer':
            return None
        seq = w.seq
        if policy == 'all_inputs':
            last = w.last_output_seq
            for n in w.needed:
                if seq[n] <= last and (seq[n] == _NEVER or self._own_timeout_ns.get(n) != 0):
                    return None
        else:
            for n in w.needed:
                if seq[n] == _NEVER:
                    return None
        if not self._all_fresh(w, t_ns):
            w.withheld_stale += 1
            return None
        return self._emit(w, t_ns)

    def tick(self, t_ns: int) -> list[Sample]:
        """Timer decision: one sample per wheel whose inputs are all present and fresh."""
        samples = []
        for w in self.wheels.values():
            if any(w.seq[n] == _NEVER for n in w.needed):
                continue
            if not self._all_fresh(w, t_ns):
                w.withheld_stale += 1
                continue
            samples.append(self._emit(w, t_ns))
        return samples

    def freshness(self, wheel: str, t_ns: int) -> Freshness:
        """Missing and stale inputs of ``wheel`` at ``t_ns`` (for diagnostics)."""
        w = self.wheels[wheel]
        missing = tuple(n for n in w.needed if w.seq[n] == _NEVER)
        age = {n: (t_ns - w.t_ns[n]) * 1e-9 for n in w.needed if w.seq[n] != _NEVER}
        stale = tuple(n for n in w.needed
                      if w.seq[n] != _NEVER and self._timeout_of(n)
                      and t_ns - w.t_ns[n] > self._timeout_of(n))
        return Freshness(missing=missing, stale=stale, age=age)

    def set_constant(self, wheel: str, name: str, value: float) -> None:
        """Fix one input of ``wheel`` to ``value``: it is never stale and never needs
        refreshing (the replay tool's ``--map NAME=NUMBER``)."""
        w = self.wheels[wheel]
        if name not in w.seq:
            raise ValueError(f'unknown input {name!r}; known: {", ".join(ALL_INPUTS)}')
        w.value[name] = float(value)
        if name in w.needed:
            w.needed.remove(name)

    def _all_fresh(self, w: WheelInputs, t_ns: int) -> bool:
        times = w.t_ns
        if self._own_timeout_ns:
            for n in w.needed:
                timeout = self._timeout_of(n)
                if timeout and times[n] < t_ns - timeout:
                    return False
            return True
        oldest = t_ns - self._timeout_ns
        for n in w.needed:
            if times[n] < oldest:
                return False
        return True

    def _emit(self, w: WheelInputs, t_ns: int) -> Sample:
        w.last_output_seq = self._seq
        w.outputs += 1
        v = w.value
        return Sample(w.name, t_ns, v['speed'], v['slip'], v['alpha'], v['fz'], v['camber'])


class TickSlots:
    """When a ``publish_on: timer`` computation is due: at most one per slot of the period
    grid ``start_ns + k * period_ns``.

    The node asks from two places. Its timer (``from_timer``) takes the *nearest* slot, so
    a timer that fires a little early or late still ticks exactly once a period. Its input
    path (``from_input``) takes a slot once it has *passed*: under an input flood the
    EventsExecutor's timer waits behind the whole backlog (it needs two trips through the
    one FIFO queue), and the input path keeps the rate. Slots missed while nobody asked are
    skipped, not made up in a burst (as a late timer does). If the clock goes back (a
    replayed ``/clock`` restarting) the grid starts again from there, with a tick.
    """

    def __init__(self, period_ns: int, start_ns: int) -> None:
        if period_ns <= 0:
            raise ValueError(f'tick period {period_ns!r} ns must be > 0')
        self.period_ns: Final[int] = int(period_ns)
        self._start_ns = int(start_ns)
        self._slot = 0          #: the last slot ticked (0: the start itself)
        self._last_ns = int(start_ns)

    def from_timer(self, now_ns: int) -> bool:
        """True when the timer's call at ``now_ns`` should tick."""
        return self._take(now_ns, (now_ns - self._start_ns + self.period_ns // 2)
                          // self.period_ns)

    def from_input(self, now_ns: int) -> bool:
        """True when a slot has passed since the last tick (an input at ``now_ns``)."""
        return self._take(now_ns, (now_ns - self._start_ns) // self.period_ns)

    def _take(self, now_ns: int, slot: int) -> bool:
        if now_ns < self._last_ns:        # time went back: a new grid from now
            self._start_ns = now_ns
            self._slot = 0
            self._last_ns = now_ns
            return True
        if slot <= self._slot:
            return False
        self._slot = slot
        self._last_ns = now_ns
        return True
