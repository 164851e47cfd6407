"""``InputSync``'s decisions computed on input streams as columns (numpy arrays).

The offline replay knows the recording in advance, so it need not feed events one by one:
``align_window`` takes one window of the stream as columns (wheel index, input index, value,
receive time per event, in receive order) and the state the earlier windows left, and
returns the samples ``InputSync`` would have produced, in the order it would have produced
them, for each policy (``all_inputs``, ``any_input``, ``timer``), and the state after the
window. ``align`` is one window holding the whole stream. The rules are ``core/sync.py``'s,
restated on arrays:

* an input is *received* at event ``i`` when the wheel has had one of its events up to ``i``
  (or the state says so); its value and time are those of its last event up to ``i``, else
  the state's (camber: 0 rad before any);
* an input is *needed* by a wheel unless it is a constant; camber only from its first event;
* *fresh* at time ``t``: every needed input received, and for each one whose timeout
  ``T`` is not 0, its last receive time ``>= t - T``. The events that are not fresh form a
  few index intervals per wheel (before every input is received, and after a gap longer
  than a timeout), computed from the gaps, not event by event;
* ``any_input``: a sample at every fresh event of the wheel;
* ``all_inputs``: the next sample after one at event ``o`` is the first fresh event at or
  after ``r(o)``, the first event by which every needed input with a non-zero timeout (a
  *waited-for* input; camber only once received by ``o``) has had an event after ``o``. The
  window's first sample is the first fresh event at or after the first event of every
  waited-for input not *refreshed* (had an event since the wheel's last sample) when the
  window starts. The chain of samples is computed a block at a time: from a sample ``a``,
  the ``j``-th events of each waited-for input after ``a`` are guessed to make the ``j``-th
  next sample (one event of each input between samples, as a recorder writes them); the
  guess is exact up to the first sample that has a waited-for input's next event at or
  before it (a repeat, a drop, a stale gap), where the next block starts. When the blocks
  stay short (messy streams) or nothing is waited for, the rest of the window is walked
  sample by sample through next-sample pointers;
* ``timer``: at tick ``k`` (after the window's first ``after[k]`` events), one sample per
  fresh wheel, with the tick time as stamp.

Between windows only the state crosses (``AlignState``: per wheel and input, received, last
time, last value, refreshed), not events: carrying the last events instead is not exact
(``docs/replay_performance.md``, "Streaming"; the counterexample is a test). Feeding a
stream window by window gives exactly the samples of ``align`` on the whole stream, for any
cut. So a long window (``align`` on a whole bag) is itself aligned in parts of 2^18 events,
which fit the caches, written into arrays sized for one sample an event (only what is
written is touched).

Per window: the events are grouped by (wheel, input) with one stable argsort of a small
key; each wheel's samples are found from those groups, and merged into emission order by
marking their events.

Only one parameter set (the timeouts) for the whole stream: the replay engine uses this for
recordings without live parameter changes and keeps ``InputSync`` for the rest. The tests
(``test/test_replay_columnar.py``, ``test/test_sync_windows.py``) hold ``align`` and
``align_window`` to ``InputSync`` on random streams cut into random windows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, NamedTuple

import numpy as np
import numpy.typing as npt

from .sync import ALL_INPUTS, POLICIES, REQUIRED_INPUTS

IntArray = npt.NDArray[np.int64]
FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
_Index = npt.NDArray[np.intp]

#: index of camber in ``ALL_INPUTS`` (the one optional input)
CAMBER: Final[int] = ALL_INPUTS.index('camber')
_N_INPUTS: Final[int] = len(ALL_INPUTS)
_REQUIRED: Final[frozenset[int]] = frozenset(ALL_INPUTS.index(n) for n in REQUIRED_INPUTS)
# Module variables, not constants: the tests make them small.
#: all_inputs chain: the first block's length (samples), its bounds, and when to walk
#: instead (after this many blocks, when they gave fewer samples than that on average)
_BLOCK0 = 1 << 14
_BLOCK_MIN = 256
_BLOCK_MAX = 1 << 16
_BLOCKS_BEFORE_WALK = 8
_MIN_MEAN_BLOCK = 48
#: longer windows are aligned a part of this many events at a time (feed policies)
_SUB_WINDOW = 1 << 18


class Aligned(NamedTuple):
    """The samples, in ``InputSync``'s emission order (by position, then wheel order)."""

    position: IntArray   #: the event (feed policies) or tick (timer) that produced it
    wheel: IntArray      #: wheel index
    t_ns: IntArray       #: decision time
    values: FloatArray   #: [n, 5] inputs in ``ALL_INPUTS`` order (a transposed [5, n] array)


@dataclass(frozen=True)
class AlignState:
    """What ``InputSync`` holds of each wheel's inputs between two windows, [n_wheels, 5]
    arrays in ``ALL_INPUTS`` order (constants: untouched)."""

    received: BoolArray    #: the input had an event
    t_ns: IntArray         #: its last receive time (-1: none)
    value: FloatArray      #: its last value (0.0: none)
    #: it had an event since the wheel's last sample (before the wheel's first: = received)
    refreshed: BoolArray

    @staticmethod
    def initial(n_wheels: int) -> AlignState:
        """The state before any event."""
        if n_wheels < 0:
            raise ValueError(f'n_wheels {n_wheels} must be >= 0')
        shape = (n_wheels, _N_INPUTS)
        return AlignState(np.zeros(shape, dtype=bool), np.full(shape, -1, dtype=np.int64),
                          np.zeros(shape), np.zeros(shape, dtype=bool))


def timeouts_ns(input_timeout: float, own: Mapping[str, float | None] | None = None
                ) -> IntArray:
    """Each input's timeout [ns] as ``InputSync`` rounds them (0 = never stale):
    ``input_timeout`` [s] unless ``own[name]`` is given."""
    default = int(round(input_timeout * 1e9))
    out = np.full(_N_INPUTS, default, dtype=np.int64)
    for k, name in enumerate(ALL_INPUTS):
        seconds = (own or {}).get(name)
        if seconds is not None:
            out[k] = int(round(seconds * 1e9))
    return out


def align(policy: str, n_wheels: int, wheel: npt.ArrayLike, name: npt.ArrayLike,
          value: npt.ArrayLike, t_ns: npt.ArrayLike, timeouts: npt.ArrayLike, *,
          constants: Mapping[tuple[int, int], float] | None = None,
          tick_after: npt.ArrayLike = (), tick_t_ns: npt.ArrayLike = ()) -> Aligned:
    """The samples of a whole stream of events: ``align_window`` from the initial state."""
    aligned, _ = align_window(policy, n_wheels, wheel, name, value, t_ns, timeouts,
                              AlignState.initial(n_wheels), constants=constants,
                              tick_after=tick_after, tick_t_ns=tick_t_ns)
    return aligned


def align_window(policy: str, n_wheels: int, wheel: npt.ArrayLike, name: npt.ArrayLike,
                 value: npt.ArrayLike, t_ns: npt.ArrayLike, timeouts: npt.ArrayLike,
                 state: AlignState, *,
                 constants: Mapping[tuple[int, int], float] | None = None,
                 tick_after: npt.ArrayLike = (), tick_t_ns: npt.ArrayLike = (),
                 base: int = 0, tick_base: int = 0) -> tuple[Aligned, AlignState]:
    """The samples of one window of a stream and the state after it (module docstring).

    ``wheel``/``name`` index the wheels and ``ALL_INPUTS``, one entry per event of the
    window in receive order; ``timeouts`` [ns] per input (``timeouts_ns``); ``state`` is
    the previous window's (``AlignState.initial`` for the first); ``constants`` fixes
    (wheel, input) to a value (such inputs must have no events); ``tick_after[k]`` is the
    number of this window's events fed before timer tick ``k`` (0 to the window's length).
    ``Aligned.position`` is ``base`` + the event's index in the window (feed policies) or
    ``tick_base`` + the tick's index (timer).
    """
    if policy not in POLICIES:
        raise ValueError(f'publish_on {policy!r} is not one of {", ".join(POLICIES)}')
    w_ev = np.asarray(wheel, dtype=np.int64)
    n_ev = np.asarray(name, dtype=np.int64)
    v_ev = np.asarray(value, dtype=np.float64)
    t_ev = np.asarray(t_ns, dtype=np.int64)
    tmo = np.asarray(timeouts, dtype=np.int64)
    if not (w_ev.shape == n_ev.shape == v_ev.shape == t_ev.shape) or w_ev.ndim != 1:
        raise ValueError('wheel, name, value and t_ns must be 1-D arrays of one length')
    if tmo.shape != (_N_INPUTS,) or bool((tmo < 0).any()):
        raise ValueError(f'timeouts must be {_N_INPUTS} values >= 0 [ns]')
    # one pass each: as unsigned, a negative index is out of range too
    if w_ev.size and (int(w_ev.view(np.uint64).max()) >= n_wheels
                      or int(n_ev.view(np.uint64).max()) >= _N_INPUTS):
        raise ValueError('wheel or input index out of range')
    shape = (n_wheels, _N_INPUTS)
    for field_name in ('received', 't_ns', 'value', 'refreshed'):
        got_shape = np.shape(getattr(state, field_name))
        if got_shape != shape:
            raise ValueError(f'state.{field_name} has shape {got_shape}, not {shape} '
                             '(n_wheels x inputs)')
    consts = {(int(cw), int(cn)): float(cv) for (cw, cn), cv in (constants or {}).items()}
    for cw, cn in consts:
        if not (0 <= cw < n_wheels and 0 <= cn < _N_INPUTS):
            raise ValueError(f'constant (wheel {cw}, input {cn}) is out of range')
    after = np.asarray(tick_after, dtype=np.int64)
    tick_t = np.asarray(tick_t_ns, dtype=np.int64)
    if after.shape != tick_t.shape or after.ndim != 1:
        raise ValueError('tick_after and tick_t_ns must be 1-D arrays of one length')
    if after.size and (int(after.min()) < 0 or int(after.max()) > w_ev.size):
        raise ValueError(f'tick_after must lie in [0, {w_ev.size}] (0 to the number of events)')

    if policy == 'timer' or w_ev.size <= _SUB_WINDOW:
        return _align(policy, n_wheels, w_ev, n_ev, v_ev, t_ev, tmo, state, consts, after,
                      tick_t, base, tick_base, None)
    # a long window, a cache-sized part at a time (the same samples: the state carries),
    # written into arrays for one sample an event at most (only what is written is touched)
    out = _Out(w_ev.size)
    for lo in range(0, w_ev.size, _SUB_WINDOW):
        hi = lo + _SUB_WINDOW
        _, state = _align(policy, n_wheels, w_ev[lo:hi], n_ev[lo:hi], v_ev[lo:hi],
                          t_ev[lo:hi], tmo, state, consts, after, tick_t, base + lo, 0, out)
    return out.result(), state


def _align(policy: str, n_wheels: int, w_ev: IntArray, n_ev: IntArray, v_ev: FloatArray,
           t_ev: IntArray, tmo: IntArray, state: AlignState,
           consts: dict[tuple[int, int], float], after: IntArray, tick_t: IntArray,
           base: int, tick_base: int, out: _Out | None) -> tuple[Aligned, AlignState]:
    win = _window(policy, n_wheels, w_ev, n_ev, v_ev, t_ev)
    for (cw, cn) in consts:
        if win.groups[cw][cn].size:
            raise ValueError(f'input {ALL_INPUTS[cn]} of wheel {cw} is a constant and has '
                             'events')
    received = np.array(state.received, dtype=bool)
    last_t = np.array(state.t_ns, dtype=np.int64)
    last_v = np.array(state.value, dtype=np.float64)
    refreshed = np.array(state.refreshed, dtype=bool)
    parts: list[_Part] = []
    for w in range(n_wheels):
        wc = _wheel(win, w, received[w], last_t[w], last_v[w], refreshed[w],
                    {cn: cv for (cw, cn), cv in consts.items() if cw == w}, tmo)
        if policy == 'timer':
            part, cut = _timer_wheel(win, wc, tmo, after, tick_t)
        elif policy == 'any_input':
            part, cut = _any_input_wheel(win, wc)
        else:
            part, cut = _all_inputs_wheel(win, wc, tmo)
        parts.append(part)
        # the state after the window: refreshed = an event at or after ``cut`` (the first
        # event fed after the wheel's last sample), or, without a sample, as before or any
        for k in range(_N_INPUTS):
            if k in wc.consts:
                continue
            events = wc.events[k]
            if events.size:
                received[w, k] = True
                last_t[w, k] = win.t[events[-1]]
                last_v[w, k] = win.v[events[-1]]
                refreshed[w, k] = (refreshed[w, k] or bool(events.size)) if cut < 0 \
                    else int(events[-1]) >= cut
            elif cut >= 0:
                refreshed[w, k] = False
    if out is None:
        out = _Out(sum(int(p.pos.size) for p in parts))
    if policy == 'timer':
        _assemble(parts, win.v, tick_t, tick_base, out)
    else:
        _assemble(parts, win.v, win.t, base, out, win.wheel)
    return out.result(), AlignState(received, last_t, last_v, refreshed)


# --- the window: events grouped by (wheel, input) ------------------------------------------

class _Window(NamedTuple):
    n: int
    wheel: npt.NDArray[np.integer[Any]]   #: wheel index per event (a small integer type)
    name: npt.NDArray[np.integer[Any]]    #: input index per event (likewise)
    v: FloatArray
    t: IntArray
    groups: list[list[_Index]]         #: [wheel][input]: the events' indices, ascending
    #: any_input only: per wheel, its events and each input's places among them
    own: list[tuple[_Index, list[_Index]]]
    t_sorted: bool                     #: receive times non-decreasing over the window
    max_dt: int                        #: the largest step between two events' times


def _window(policy: str, n_wheels: int, w_ev: IntArray, n_ev: IntArray, v_ev: FloatArray,
            t_ev: IntArray) -> _Window:
    n = int(w_ev.size)
    n_keys = n_wheels * _N_INPUTS
    small: type[np.integer[Any]] = (np.uint8 if n_keys < 255 else np.uint16
                                    if n_keys < 65535 else np.int64)
    w_small: npt.NDArray[np.integer[Any]] = w_ev.astype(small)
    n_small: npt.NDArray[np.integer[Any]] = n_ev.astype(small)
    groups: list[list[_Index]] = []
    own: list[tuple[_Index, list[_Index]]] = []
    if policy == 'any_input':
        # this policy also needs each wheel's own events: split by wheel, then by input
        for w in range(n_wheels):
            mine = np.flatnonzero(w_small == w)
            names = n_small.take(mine)
            locs = [np.flatnonzero(names == k) for k in range(_N_INPUTS)]
            own.append((mine, locs))
            groups.append([mine.take(loc) for loc in locs])
    else:
        key: npt.NDArray[np.integer[Any]] = w_small * small(_N_INPUTS) + n_small
        order = np.argsort(key, kind='stable')
        edges = np.searchsorted(key.take(order), np.arange(n_keys + 1, dtype=small)).tolist()
        groups = [[order[edges[w * _N_INPUTS + k]:edges[w * _N_INPUTS + k + 1]]
                   for k in range(_N_INPUTS)] for w in range(n_wheels)]
    if n > 1:
        dt = np.diff(t_ev)
        t_sorted = bool(dt.min() >= 0)
        max_dt = int(dt.max())
    else:
        t_sorted, max_dt = True, 0
    return _Window(n, w_small, n_small, v_ev, t_ev, groups, own, t_sorted, max_dt)


# --- one wheel: its carried state and the events that are not fresh ------------------------

class _Gaps(NamedTuple):
    """The wheel's events that are not fresh: within [start, end) index intervals (sorted,
    disjoint; an end is a fresh event of the wheel or the window's end)."""

    start: IntArray
    end: IntArray

    def first(self, x: IntArray) -> IntArray:
        """The first fresh event of the wheel at or after each of ``x`` (events of the
        wheel, ascending; the window's length: none)."""
        if not self.start.size:
            return x
        if self.start.size == 1:
            s, e = int(self.start[0]), int(self.end[0])
            if s == 0:
                return np.maximum(x, e)
            return np.where((x >= s) & (x < e), e, x)
        r = np.searchsorted(self.start, x, side='right') - 1
        end = self.end.take(np.maximum(r, 0))
        return np.where((r >= 0) & (x < end), end, x)

    def first1(self, x: int) -> int:
        r = int(np.searchsorted(self.start, x, side='right')) - 1
        return int(self.end[r]) if r >= 0 and x < int(self.end[r]) else x


class _WheelCtx(NamedTuple):
    w: int
    events: list[_Index]       #: per input: the wheel's events of it in the window
    received: list[bool]       #: carried state (Python values)
    t_ns: list[int]
    value: list[float]
    refreshed: list[bool]
    consts: dict[int, float]
    needed: list[int]          #: inputs the wheel needs once received (camber: from first)
    gaps: _Gaps


def _wheel(win: _Window, w: int, received: BoolArray, t_ns: IntArray, value: FloatArray,
           refreshed: BoolArray, consts: dict[int, float], tmo: IntArray) -> _WheelCtx:
    events = win.groups[w]
    rec = received.tolist()
    needed = [k for k in range(_N_INPUTS) if k not in consts
              and (k in _REQUIRED or rec[k] or events[k].size)]
    wc = _WheelCtx(w, events, rec, t_ns.tolist(), value.tolist(), refreshed.tolist(),
                   consts, needed, _Gaps(np.zeros(0, np.int64), np.zeros(0, np.int64)))
    return wc._replace(gaps=_not_fresh(win, wc, tmo))


def _not_fresh(win: _Window, wc: _WheelCtx, tmo: IntArray) -> _Gaps:
    n, t = win.n, win.t
    lo: list[int] = []          # intervals, one by one
    hi: list[int] = []
    lo_many: list[IntArray] = []  # and many at a time
    hi_many: list[IntArray] = []
    for k in wc.needed:   # not received yet (camber: not needed before its first event)
        if k != CAMBER and not wc.received[k]:
            lo.append(0)
            hi.append(int(wc.events[k][0]) if wc.events[k].size else n)
    stale = [k for k in wc.needed if tmo[k]]
    if stale and n and not win.t_sorted:
        a, b = _stale_unsorted(win, wc, tmo, stale)
        lo_many.append(a)
        hi_many.append(b)
    elif stale and n:
        last = int(t[-1])
        for k in stale:
            ev, timeout = wc.events[k], int(tmo[k])
            # an event i is stale for k when t[i] > (k's last time up to i) + timeout; with
            # sorted times the stale events after one time are an index range
            if wc.received[k]:   # before k's first event: its carried time
                thr = wc.t_ns[k] + timeout
                upto = int(ev[0]) if ev.size else n
                if (int(t[upto]) if upto < n else last) > thr:
                    lo.append(int(np.searchsorted(t, thr, side='right')))
                    hi.append(upto)
            if not ev.size:
                continue
            # between two of k's events: the time gap is at most the index gap x max step
            if ev.size > 1 and int((ev[1:] - ev[:-1]).max()) * win.max_dt > timeout:
                te = t.take(ev)
                big = np.flatnonzero(te[1:] - te[:-1] > timeout)
                if big.size:
                    lo_many.append(np.searchsorted(t, te.take(big) + timeout, side='right'))
                    hi_many.append(ev.take(big + 1).astype(np.int64))
            thr = int(t[ev[-1]]) + timeout
            if last > thr:   # after its last event
                lo.append(int(np.searchsorted(t, thr, side='right')))
                hi.append(n)
    if not lo_many:
        one = [(a, b) for a, b in zip(lo, hi, strict=True) if a < b]
        if len(one) <= 1:
            return _Gaps(np.asarray([a for a, _ in one], dtype=np.int64),
                         np.asarray([b for _, b in one], dtype=np.int64))
    s = np.concatenate([np.asarray(lo, dtype=np.int64)] + lo_many)
    e = np.concatenate([np.asarray(hi, dtype=np.int64)] + hi_many)
    keep = s < e
    s, e = s[keep], e[keep]
    if s.size > 1:
        order = np.argsort(s, kind='stable')
        s, e = s[order], e[order]
        reach = np.maximum.accumulate(e)
        new = np.ones(s.size, dtype=bool)
        new[1:] = s[1:] > reach[:-1]
        heads = np.flatnonzero(new)
        s, e = s[heads], np.maximum.reduceat(e, heads)
    return _Gaps(s, e)


def _stale_unsorted(win: _Window, wc: _WheelCtx, tmo: IntArray, stale: list[int]
                    ) -> tuple[IntArray, IntArray]:
    """Stale intervals event by event (receive times not sorted in the window)."""
    mine = np.flatnonzero(win.wheel == wc.w)
    m = mine.size
    if not m:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    tl = win.t.take(mine)
    bad = np.zeros(m, dtype=bool)
    for k in stale:
        ev, timeout = wc.events[k], int(tmo[k])
        loc = np.searchsorted(mine, ev)
        first = wc.t_ns[k] + timeout if wc.received[k] else np.iinfo(np.int64).max
        thr = np.repeat(np.concatenate(([first], win.t.take(ev) + timeout)),
                        np.diff(np.concatenate(([0], loc, [m]))))
        bad |= tl > thr
    edges = np.diff(np.concatenate(([0], bad.view(np.int8), [0])))
    lo = np.flatnonzero(edges == 1)
    hi = np.flatnonzero(edges == -1)
    ends = np.where(hi < m, mine.take(np.minimum(hi, m - 1)), win.n)
    return mine.take(lo).astype(np.int64), ends.astype(np.int64)


# --- the policies, one wheel at a time -------------------------------------------------------

class _Part(NamedTuple):
    """One wheel's samples: positions (events or ticks, ascending) and each input's values
    (values; or the events they come from, ``fill`` for the first ``p`` before any; or a
    constant)."""

    w: int
    pos: _Index
    cols: list[tuple[FloatArray | None, _Index | None, int, float]]


def _values_from(wc: _WheelCtx, k: int, pos: _Index,
                 src: _Index | None) -> tuple[FloatArray | None, _Index | None, int, float]:
    """Input ``k``'s column at the samples ``pos``: from its events ``src`` (the last event
    up to each sample; None: looked up), the carried value before its first event."""
    if k in wc.consts:
        return None, None, 0, wc.consts[k]
    ev = wc.events[k]
    if not ev.size or not pos.size:
        return None, None, 0, wc.value[k]
    p = int(np.searchsorted(pos, ev[0], side='left'))   # samples before the first event
    if src is None:
        idx = np.searchsorted(ev, pos[p:], side='right') - 1
        src = np.concatenate((np.zeros(p, np.intp), ev.take(idx)))
    return None, src, p, wc.value[k]


def _timer_wheel(win: _Window, wc: _WheelCtx, tmo: IntArray, after: IntArray,
                 tick_t: IntArray) -> tuple[_Part, int]:
    ok = np.ones(after.size, dtype=bool)
    cols: list[tuple[FloatArray | None, _Index | None, int, float]] = []
    for k in range(_N_INPUTS):
        if k in wc.consts:
            cols.append((None, None, 0, wc.consts[k]))
            continue
        ev = wc.events[k]
        if ev.size:
            idx = np.searchsorted(ev, after, side='left') - 1
            got = idx >= 0
            src = ev.take(np.maximum(idx, 0))
            times = np.where(got, win.t.take(src), wc.t_ns[k])
            vals = np.where(got, win.v.take(src), wc.value[k])
            got |= wc.received[k]
        else:
            got = np.full(after.size, wc.received[k])
            times = np.full(after.size, wc.t_ns[k], dtype=np.int64)
            vals = np.full(after.size, wc.value[k])
        cols.append((vals, None, 0, 0.0))
        if k not in wc.needed:
            continue
        fresh = got if not tmo[k] else got & (times >= tick_t - tmo[k])
        ok &= (~got | fresh) if k == CAMBER else fresh   # camber: needed once received
    keep = np.flatnonzero(ok)
    cols = [(c[0].take(keep) if c[0] is not None else None, None, 0, c[3]) for c in cols]
    cut = int(after[keep[-1]]) if keep.size else -1
    return _Part(wc.w, keep, cols), cut


def _any_input_wheel(win: _Window, wc: _WheelCtx) -> tuple[_Part, int]:
    mine, locs = win.own[wc.w]
    m = mine.size
    if not m:
        return _Part(wc.w, np.zeros(0, np.intp), []), -1
    gaps = wc.gaps
    if not gaps.start.size:
        sel: slice | _Index = slice(0, m)
    elif gaps.start.size == 1 and int(gaps.start[0]) == 0:
        sel = slice(int(np.searchsorted(mine, gaps.end[0], side='left')), m)
    else:
        sel = np.flatnonzero(gaps.first(mine) == mine)
    pos = mine[sel]
    cols: list[tuple[FloatArray | None, _Index | None, int, float]] = []
    for k in range(_N_INPUTS):
        ev = wc.events[k]
        if k in wc.consts or not ev.size:
            cols.append((None, None, 0, wc.consts.get(k, wc.value[k])))
            continue
        # the value at each of the wheel's events: the last of k's up to it (a run length
        # per event of k; the carried value before the first)
        vals = np.repeat(np.concatenate(([wc.value[k]], win.v.take(ev))),
                         np.diff(np.concatenate(([0], locs[k], [m]))))
        cols.append((vals[sel], None, 0, 0.0))
    cut = int(pos[-1]) + 1 if pos.size else -1
    return _Part(wc.w, pos, cols), cut


def _all_inputs_wheel(win: _Window, wc: _WheelCtx, tmo: IntArray) -> tuple[_Part, int]:
    pieces, known = _chain(win, wc, tmo)
    if not pieces:
        return _Part(wc.w, np.zeros(0, np.intp), []), -1
    pos = np.concatenate(pieces) if len(pieces) > 1 else pieces[0]
    cols = []
    for k in range(_N_INPUTS):
        src = known.get(k)
        cols.append(_values_from(wc, k, pos, None if src is None else
                                 np.concatenate(src) if len(src) > 1 else src[0]))
    return _Part(wc.w, pos, cols), int(pos[-1]) + 1


def _chain(win: _Window, wc: _WheelCtx, tmo: IntArray
           ) -> tuple[list[_Index], dict[int, list[_Index]]]:
    """The wheel's ``all_inputs`` samples in the window (pieces to concatenate) and, for
    the waited-for inputs the chain knows them of, the event each sample takes its value
    from (pieces likewise; an input missing from a piece is looked up afterwards)."""
    n, ev = win.n, wc.events
    present = [int(e[0]) for e in ev if e.size]
    if not present:
        return [], {}
    waited = [k for k in wc.needed if tmo[k]]
    cam = CAMBER in waited
    cam_first = int(ev[CAMBER][0]) if cam and ev[CAMBER].size else n
    # the first sample: every waited-for input not refreshed has had an event (camber only
    # if received: else its first event refreshes it)
    ready = min(present)
    for k in waited:
        if wc.refreshed[k] or (k == CAMBER and not wc.received[k]):
            continue
        if not ev[k].size:
            return [], {}
        ready = max(ready, int(ev[k][0]))
    a = wc.gaps.first1(ready)
    if a >= n:
        return [], {}
    pieces: list[_Index] = [np.asarray([a], dtype=np.intp)]
    known: dict[int, list[_Index]] = {k: [_last_event(ev[k], a)] for k in waited
                                      if ev[k].size}
    block, blocks, taken = _BLOCK0, 0, 0
    while True:
        cam_in = cam and (wc.received[CAMBER] or cam_first <= a)
        ks = [k for k in waited if k != CAMBER or cam_in]
        if not ks or (blocks >= _BLOCKS_BEFORE_WALK and taken < _MIN_MEAN_BLOCK * blocks):
            rest = _walk(win, wc, waited, a)
            if rest.size:
                pieces.append(rest)
                known.clear()
            return pieces, known
        blocks += 1
        starts = [int(np.searchsorted(ev[k], a, side='right')) for k in ks]
        avail = min(int(ev[k].size) - s for k, s in zip(ks, starts, strict=True))
        if avail <= 0:
            return pieces, known   # a waited-for input has no event after the last sample
        size = min(avail, block)
        q = [ev[k][s:s + size] for k, s in zip(ks, starts, strict=True)]
        latest, earliest = q[0], q[0]
        for x in q[1:]:
            latest = np.maximum(latest, x)
            earliest = np.minimum(earliest, x)
        # guess: the j-th sample after a is the first fresh event at or after the j-th
        # events of every waited-for input; exact while no waited-for input's next event
        # lies at or before a guessed sample
        guess = wc.gaps.first(latest)
        valid, ends = size, size == avail
        bad = np.flatnonzero(guess[:-1] >= earliest[1:])
        if bad.size:
            valid, ends = int(bad[0]) + 1, False
        beyond = int(np.searchsorted(guess, n, side='left'))   # no fresh event left
        if beyond < valid:
            valid, ends = beyond, True
        if cam and not cam_in and cam_first < n:
            joins = int(np.searchsorted(guess, cam_first, side='left'))
            if joins < valid:   # the sample at or after camber's first event: camber joins
                valid, ends = joins + 1, False
        if valid:
            g = guess[:valid]
            pieces.append(g)
            a = int(g[-1])
            # the last event of each waited-for input up to the j-th sample is its j-th
            # event after the anchor, except (maybe) for the block's last sample: looked up
            for k, x in zip(ks, q, strict=True):
                if k in known:
                    known[k] += [x[:valid - 1], _last_event(ev[k], a)]
            if CAMBER in known and CAMBER not in ks:
                del known[CAMBER]
            taken += valid
        if ends:
            return pieces, known
        block = min(_BLOCK_MAX, block * 2) if valid == size else max(_BLOCK_MIN, 2 * valid)


def _last_event(ev: _Index, a: int) -> _Index:
    """[the last of ``ev`` at or before ``a``] (its first if none: a sample before the
    input's first event takes the carried value)."""
    i = int(np.searchsorted(ev, a, side='right')) - 1
    return ev[max(i, 0):max(i, 0) + 1]


def _walk(win: _Window, wc: _WheelCtx, waited: list[int], a: int) -> _Index:
    """The samples after the sample at event ``a``, walked one at a time through
    next-sample pointers over the wheel's events from ``a`` on."""
    sub = np.flatnonzero(win.wheel[a:] == wc.w) + a      # sub[0] == a
    m = int(sub.size)
    names = win.name.take(sub)
    ready = np.arange(1, m + 1)       # one sample an event at most
    cam_had = wc.received[CAMBER] or (wc.events[CAMBER].size > 0
                                      and int(wc.events[CAMBER][0]) <= a)
    for k in waited:
        loc = np.flatnonzero(names == k)
        if k == CAMBER and not cam_had and not loc.size:
            continue                  # never received: never waited for
        # k's first event after each of the wheel's events (m: none), a run per event
        first_after = np.repeat(np.append(loc, m), np.diff(np.concatenate(([0], loc, [m]))))
        if k == CAMBER and not cam_had:
            first_after[:loc[0]] = 0  # waited for once received
        np.maximum(ready, first_after, out=ready)
    np.minimum(ready, m, out=ready)
    if wc.gaps.start.size:            # the first fresh event at or after each
        local = np.arange(m)
        first_fresh = np.minimum.accumulate(
            np.where(wc.gaps.first(sub) == sub, local, m)[::-1])[::-1]
        step = np.append(first_fresh, m).take(ready).tolist()
    else:
        step = ready.tolist()
    chain: list[int] = []
    o = step[0]
    while o < m:
        chain.append(o)
        o = step[o]
    return sub.take(np.asarray(chain, dtype=np.intp))


# --- the samples of every wheel, in emission order -------------------------------------------

class _Out:
    """The samples written so far into arrays of a given capacity."""

    def __init__(self, capacity: int) -> None:
        self.n = 0
        self.position = np.empty(capacity, dtype=np.int64)
        self.wheel = np.empty(capacity, dtype=np.int64)
        self.t_ns = np.empty(capacity, dtype=np.int64)
        self.values = np.empty((_N_INPUTS, capacity))

    def result(self) -> Aligned:
        n = self.n
        return Aligned(self.position[:n], self.wheel[:n], self.t_ns[:n], self.values[:, :n].T)


def _assemble(parts: list[_Part], v: FloatArray, times: IntArray, base: int, out: _Out,
              events: npt.NDArray[np.integer[Any]] | None = None) -> None:
    """Append the wheels' samples to ``out`` in emission order (by position, then wheel).
    ``events``: the window's wheel per event when the positions are events (feed policies:
    each position is one wheel's), for merging without a sort."""
    filled = [p for p in parts if p.pos.size]
    total = sum(int(p.pos.size) for p in filled)
    if not total:
        return
    at = slice(out.n, out.n + total)
    out.n += total
    pos = out.position[at]
    wheel = out.wheel[at]
    rows: list[_Index | slice] = []      # each part's rows among the window's samples
    if len(filled) == 1:
        pos[...] = filled[0].pos
        wheel.fill(filled[0].w)
        rows = [slice(0, total)]
    elif events is not None:
        mark = np.zeros(events.size, dtype=bool)
        for p in filled:
            mark[p.pos] = True
        order = np.flatnonzero(mark)
        pos[...] = order
        whose = events.take(order)
        wheel[...] = whose
        rows = [np.flatnonzero(whose == p.w) for p in filled]
    else:
        pos_cat = np.concatenate([p.pos for p in filled])
        perm = np.argsort(pos_cat, kind='stable')
        inverse = np.empty(total, dtype=np.intp)
        inverse[perm] = np.arange(total)
        pos_cat.take(perm, out=pos)
        np.repeat(np.asarray([p.w for p in filled], dtype=np.int64),
                  [int(p.pos.size) for p in filled]).take(perm, out=wheel)
        edges = np.cumsum([0] + [int(p.pos.size) for p in filled]).tolist()
        rows = [inverse[a:b] for a, b in zip(edges[:-1], edges[1:], strict=True)]
    times.take(pos, out=out.t_ns[at])
    pos += base
    for k in range(_N_INPUTS):
        row = out.values[k, at]
        cols = [p.cols[k] for p in filled]
        if all(c[0] is None and c[1] is None for c in cols) \
                and len({np.float64(c[3]).tobytes() for c in cols}) == 1:
            row.fill(cols[0][3])     # one value (bit for bit: -0.0 is not 0.0): no gather
            continue
        for r, (vals, src, before, fill) in zip(rows, cols, strict=True):
            if vals is not None:
                row[r] = vals
            elif src is not None:
                if isinstance(r, slice):
                    row[:before] = fill
                    v.take(src[before:], out=row[before:])
                else:
                    row[r[:before]] = fill
                    row[r[before:]] = v.take(src[before:])
            else:
                row[r] = fill


def stream_columns(events: Sequence[tuple[int, int, float, int]]
                   ) -> tuple[IntArray, IntArray, FloatArray, IntArray]:
    """(wheel, name, value, t_ns) columns from (wheel, name, value, t_ns) tuples."""
    if not events:
        return (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0),
                np.zeros(0, np.int64))
    w, n, v, t = zip(*events, strict=True)
    return (np.asarray(w, dtype=np.int64), np.asarray(n, dtype=np.int64),
            np.asarray(v, dtype=np.float64), np.asarray(t, dtype=np.int64))
